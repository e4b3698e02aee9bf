"""energy: total mechanical energy rising by more than the actuators' work allows.

residual r = dE - W, with W the work of the actuators (and of gravity compensation) within
the step. Energy that the model loses (damping, friction, contacts) makes r negative, so the
check is one-sided: r <= tol. E comes from mj_energyPos/mj_energyVel on the kinematics mj_step
left (see snapshot.py), so the balance needs no extra mj_forward.

W is metered substep by substep in generalized coordinates (detectors/substeps.py): right by
construction for every transmission and every gain, bias and activation type, since what
moved the model is qfrc_actuator, whatever produced it; a position servo's or a muscle's
changing force is followed substep by substep, so the energy a servo stores and gives back
is its own work, not a residual. With semi-implicit Euler and the implicit integrators the
work of the constraint forces is metered too (`exact`): the residual is then only the
integrator's error and whatever changed the state with no force doing it, and the default
tolerance can be small (ENERGY_FLOOR_EXACT_J). Under RK4, and where the env's substeps cannot
be metered, soft contacts and joint limits are not in W: the tolerance is wider, and energy
released by joint limits is credited on the slow path (limit_work). Unmetered, W falls back
to an end-of-step estimate (force x displacement of each actuator's joint or length).

The balance itself can break: a kick that spins a 5 g finger at 2 rad per timestep makes its
limit and contact forces do thousands of joules of meaningless work within the step, which
would hide the energy the kick added. Where the constraints' metered work exceeds ten times
what the step could hold (both ends' kinetic energy, the actuators' work and the tolerance;
clean running on the corpus peaks at 3.8 times), the step is reported as energy from
nowhere too: the accounting, and so the physics, did not resolve it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from detectors.findings import ENERGY, Violation
from detectors.model_facts import ModelFacts
from detectors.profile import Profile
from detectors.snapshot import Snapshot


@dataclass(frozen=True, eq=False)
class EnergyConfig:
    """Work W = sum_i force_i * gear_i * d(coordinate_i) over one env step.

    For an actuator on a hinge or slide joint the coordinate is that joint's qpos, read at the
    end of the step; otherwise it is MuJoCo's actuator_length (gear 1), which mj_step leaves
    at its last evaluation. With motors the force is constant within the step, so with joint
    coordinates W is exact (measured on the eleven v5 envs: the residual's maximum drops up
    to 14 J on Euler models and is unchanged on RK4 ones, compared with actuator_length).
    """

    tol_j: float
    reset_tol_j: float
    metered: bool  # W from the substep meter (else the end-of-step estimate below)
    exact: bool  # the metered W holds every force the step applied, constraints included
    work_at: int  # where Snapshot.flat holds the metered work (and next, the constraints' part)
    kinetic_at: int  # where Snapshot.flat holds the kinetic energy
    force: slice  # where Snapshot.flat holds the actuator forces
    work_index: NDArray[np.intp]  # per actuator: index into Snapshot.flat of its coordinate
    work_gear: NDArray[np.float64]
    # Limited hinge/slide joints: where Snapshot.flat holds their position and their
    # generalized constraint force, their range, and how near a limit counts as at it.
    limit_qpos: NDArray[np.intp]
    limit_force: NDArray[np.intp]
    limit_lo: NDArray[np.float64]
    limit_hi: NDArray[np.float64]
    limit_band: NDArray[np.float64]

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile, metered: bool = False,
              exact: bool = False) -> EnergyConfig:
        exact = metered and exact
        tol, reset = profile.energy_tolerances(facts, exact)
        cut = facts.layout
        index = np.arange(cut[3], cut[4], dtype=np.intp)
        gear = np.ones(facts.nu)
        for i, (qpos_index, g) in enumerate(facts.actuator_joint):
            if qpos_index >= 0:
                index[i], gear[i] = qpos_index, g
        lim = np.array(facts.limited_joints, dtype=np.float64).reshape(-1, 4)
        frc = cut[9]  # where the generalized constraint forces begin
        return cls(tol, reset, metered, exact, cut[10], cut[5] + 1, slice(cut[4], cut[5]), index,
                   gear,
                   lim[:, 0].astype(np.intp),
                   frc + lim[:, 1].astype(np.intp), lim[:, 2], lim[:, 3],
                   0.02 * (lim[:, 3] - lim[:, 2]))


def limit_work(prev: Snapshot, cur: Snapshot, cfg: EnergyConfig) -> float:
    """Work of joint-limit constraint forces on joints at (or past) a limit in this step.

    MuJoCo's limits are soft: a joint pressed into one stores energy that E does not count
    and gives it back on release (InvertedPendulum's learned policy braking at the rail's end:
    actuator work -4.9 J, E unchanged). That release is physics, not a glitch, so it is
    credited on the slow path, with the constraint force as mj_step left it.
    """
    if not cfg.limit_qpos.size or cfg.exact:  # exact: the limits' work is in W already
        return 0.0
    q0, q1 = prev.flat[cfg.limit_qpos], cur.flat[cfg.limit_qpos]
    near = np.minimum(np.minimum(q0, q1) - cfg.limit_lo, cfg.limit_hi - np.maximum(q0, q1))
    at = near <= cfg.limit_band
    if not at.any():
        return 0.0
    return float((cur.flat[cfg.limit_force[at]] * (q1[at] - q0[at])).sum())


def energy_residual(prev: Snapshot, cur: Snapshot, cfg: EnergyConfig) -> tuple[float, float]:
    """(residual r, actuator work W) in J for the step prev -> cur."""
    work = float(cur.flat[cfg.work_at]) if cfg.metered else math.nan
    if math.isnan(work):  # not metered, or MuJoCo was stepped behind the meter's back
        index = cfg.work_index
        work = float((cur.flat[cfg.force] * cfg.work_gear).dot(
            cur.flat[index] - prev.flat[index]))
    return cur.energy - prev.energy - work, work


CONSISTENCY_RATIO = 10.0


def unresolved_ratio(prev: Snapshot, cur: Snapshot, cfg: EnergyConfig, tol: float) -> float:
    """The constraints' metered work over what the step could hold (> 1: not resolved)."""
    if not cfg.exact:
        return 0.0
    at, ke = cfg.work_at, cfg.kinetic_at
    constraint = float(cur.flat[at + 1])
    scale = prev.flat[ke] + cur.flat[ke] + abs(float(cur.flat[at]) - constraint) + tol
    return constraint / (CONSISTENCY_RATIO * scale)


def energy(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: EnergyConfig
) -> list[Violation]:
    if prev is None:
        return []
    residual, work = energy_residual(prev, cur, cfg)
    tol = cfg.reset_tol_j if prev.after_reset else cfg.tol_j
    unresolved = unresolved_ratio(prev, cur, cfg, tol)
    if unresolved > 1.0:
        constraint = float(cur.flat[cfg.work_at + 1])
        return [Violation(
            detector=ENERGY,
            frame=cur.frame,
            severity=unresolved,
            message=(f"constraint forces did {constraint:+.3f} J of work in one step while "
                     f"the energy changed {cur.energy - prev.energy:+.3f} J: more than "
                     f"{CONSISTENCY_RATIO:g}x what the step holds, the physics did not "
                     "resolve it (energy from nowhere cannot be ruled out)"),
            evidence={"energy_before_j": prev.energy, "energy_after_j": cur.energy,
                      "actuator_work_j": work - constraint, "constraint_work_j": constraint,
                      "ratio": unresolved * CONSISTENCY_RATIO, "tolerance_j": tol,
                      "after_reset": prev.after_reset},
        )]
    if not residual > tol:
        return []
    limits = limit_work(prev, cur, cfg)
    residual -= limits
    if not residual > tol:
        return []
    return [Violation(
        detector=ENERGY,
        frame=cur.frame,
        severity=residual / tol,
        message=(f"energy rose {cur.energy - prev.energy:+.3f} J with actuator work "
                 f"{work:+.3f} J and joint-limit work {limits:+.3f} J: residual "
                 f"{residual:+.3f} J > tolerance {tol:.3f} J"
                 + (" (first step after reset)" if prev.after_reset else "")),
        evidence={"energy_before_j": prev.energy, "energy_after_j": cur.energy,
                  "actuator_work_j": work, "joint_limit_work_j": limits,
                  "residual_j": residual, "tolerance_j": tol,
                  "after_reset": prev.after_reset},
    )]
