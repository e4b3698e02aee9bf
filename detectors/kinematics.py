"""kinematics: a change of position over the step that no velocity explains (a teleport).

MuJoCo moves every hinge, slide and free-joint translation by h * velocity each substep, so
over an env step q_end - q_start = h * sum(v) to rounding (semi-implicit Euler and the
implicit integrators; RK4 within the slack of its stage velocities, see substeps.py). A
bad state restore, a write into qpos between substeps, or a solver that shoves a body out of
the floor and back within the step all break that identity, even when the step ends in a
plausible pose with no deep contact left (the teleports penetration cannot see).

Tolerance per coordinate: `kinematics_tol_size` (a fraction of the moving parts' size for lengths,
radians for angles, both from the Profile) plus 3x the integrator's slack. Where the env's
substeps are not metered the check is off (`enabled` False), since end-of-step velocities do
not pin the path down.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from detectors.findings import KINEMATICS, Violation
from detectors.model_facts import ModelFacts
from detectors.profile import Profile
from detectors.snapshot import Snapshot

SLACK_SCALE = 3.0  # RK4: stage velocities seen up to 1.9x the trapezoid's slack (Ant-v5)


@dataclass(frozen=True, eq=False)
class KinematicsConfig:
    enabled: bool
    error: slice  # where Snapshot.flat holds the displacement errors
    slack: slice
    tol: NDArray[np.float64]  # per linear coordinate: m or rad
    labels: tuple[str, ...]  # per linear coordinate, for messages

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile, model: mujoco.MjModel,
              metered: bool) -> KinematicsConfig:
        cut = facts.layout
        labels, angular = _coordinate_labels(model, facts)
        tol = np.where(angular, profile.kinematics_tol_rad,
                       profile.kinematics_tol_size * facts.size)
        return cls(metered and facts.linear_qpos.size > 0, slice(cut[11], cut[12]),
                   slice(cut[12], cut[13]), tol, labels)


def _coordinate_labels(model: mujoco.MjModel,
                       facts: ModelFacts) -> tuple[tuple[str, ...], NDArray[np.bool_]]:
    by_qpos: dict[int, tuple[str, bool]] = {}
    for j in range(model.njnt):
        kind, q = int(model.jnt_type[j]), int(model.jnt_qposadr[j])
        body = facts.body_names[int(model.jnt_bodyid[j])]
        name = model.joint(j).name or f"#{j}"
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            for k, axis in enumerate("xyz"):
                by_qpos[q + k] = (f'free joint "{name}" {axis} (body "{body}")', False)
        else:
            kind_name = "hinge" if kind == mujoco.mjtJoint.mjJNT_HINGE else "slide"
            by_qpos[q] = (f'{kind_name} joint "{name}" (body "{body}")',
                          kind == mujoco.mjtJoint.mjJNT_HINGE)
    labels = tuple(by_qpos[int(q)][0] for q in facts.linear_qpos)
    angular = np.array([by_qpos[int(q)][1] for q in facts.linear_qpos], dtype=bool)
    return labels, angular


def displacement_ratio(cur: Snapshot, cfg: KinematicsConfig) -> NDArray[np.float64]:
    """Per coordinate: unexplained displacement / its tolerance (clean when all <= 1)."""
    flat = cur.flat
    return np.abs(flat[cfg.error]) / (cfg.tol + SLACK_SCALE * flat[cfg.slack])


def kinematics(prev: Snapshot | None, cur: Snapshot, action: object,
               cfg: KinematicsConfig) -> list[Violation]:
    if not cfg.enabled:
        return []
    ratio = displacement_ratio(cur, cfg)
    i = int(ratio.argmax())
    worst = float(ratio[i])
    if not worst > 1.0:
        return []
    error = float(cur.flat[cfg.error][i])
    over = np.flatnonzero(ratio > 1.0)
    return [Violation(
        detector=KINEMATICS,
        frame=cur.frame,
        severity=worst,
        message=(f"{cfg.labels[i]} moved {error:+.4g} beyond what its velocity explains "
                 f"(tolerance {abs(error) / worst:.3g}); {over.size} coordinate(s) "
                 "changed with no velocity to move them"),
        evidence={"coordinate": cfg.labels[i], "unexplained": error,
                  "tolerance": abs(error) / worst,
                  "coordinates_over": [cfg.labels[k] for k in over[:16]]},
    )]
