"""instability: NaN/Inf or huge values, MuJoCo's silent auto-reset, impossible velocities.

On a bad qpos/qvel/qacc MuJoCo calls mj_resetData inside mj_step and carries on, so the env
returns a healthy-looking pose. Two signs survive: simulated time no longer advanced by
frame_skip * timestep, and the warning counters (compared with the previous snapshot, the way
dm_control diffs them around a step).

The common case costs two numpy calls: one weighted squared norm of the whole state, where
each element's weight is 1/limit^2 (the huge-value limit, or the dof's velocity limit), so the
state is sound exactly when that norm is <= 1 (NaN and Inf propagate into it). Only a state
that fails it is examined element by element.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from detectors.findings import INSTABILITY, Violation
from detectors.model_facts import ModelFacts
from detectors.profile import Profile
from detectors.snapshot import BAD_STATE_WARNINGS, WARN_NAMES, Snapshot

# Severity of a non-finite value or a MuJoCo bad-state warning: there is no finite ratio to
# report, JSON has no Infinity, and it must sort above every finite ratio.
NONFINITE_SEVERITY = 1e300


@dataclass(frozen=True, eq=False)
class InstabilityConfig:
    huge: float
    huge_sq: float
    state: slice
    state_weight: NDArray[np.float64]  # 1/limit^2 per element of Snapshot.state
    velocity_limit: NDArray[np.float64]
    step_time: float
    time_tol: float

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> InstabilityConfig:
        huge = profile.huge
        limit = facts.velocity_limit * profile.velocity_scale
        weight = np.full(facts.nq + facts.nv + facts.na + facts.nu, 1.0 / huge**2)
        weight[facts.nq : facts.nq + facts.nv] = np.maximum(1.0 / huge**2, 1.0 / limit**2)
        return cls(huge, huge**2, slice(0, len(weight)), weight, limit,
                   facts.frame_skip * facts.timestep, 0.5 * facts.timestep)


def square_norm(values: Any) -> float:
    """|x|^2 of a float array or float (NaN if it holds a NaN), 0 for anything else.
    ndarray.dot on a 1-D array is the cheapest numpy call that sees every element."""
    if type(values) is np.ndarray:
        if values.dtype.kind != "f":
            return 0.0
        return values.dot(values) if values.ndim == 1 else float(np.vdot(values, values))
    if isinstance(values, float):
        return values * values
    return 0.0


def _severity(value: float, limit: float) -> float:
    return value / limit if math.isfinite(value) else NONFINITE_SEVERITY


def _state_findings(cur: Snapshot, cfg: InstabilityConfig) -> list[Violation]:
    """The slow path: name what is wrong with a state that failed the weighted norm."""
    out: list[Violation] = []
    where: dict[str, list[int]] = {}
    peak = 0.0
    for name in ("qpos", "qvel", "act", "ctrl"):
        arr = getattr(cur, name)
        bad = np.flatnonzero(~(np.abs(arr) <= cfg.huge))
        if bad.size:
            where[name] = bad[:16].tolist()
            part = float(np.abs(arr[bad]).max()) if np.isfinite(arr[bad]).all() else math.inf
            peak = max(peak, part) if not math.isnan(part) else math.inf
    if where:
        out.append(Violation(
            INSTABILITY, cur.frame, _severity(peak, cfg.huge),
            f"non-finite or huge physics state (max |x| = {peak:.4g}, limit {cfg.huge:.3g}) "
            f"at {where}",
            {"kind": "state", "where": where, "peak": peak, "limit": cfg.huge},
        ))
        return out
    state = cur.flat[cfg.state]
    ratio = np.abs(cur.qvel) / cfg.velocity_limit
    norm = float(np.sqrt((state * state) @ cfg.state_weight))
    i = int(ratio.argmax())
    out.append(Violation(
        INSTABILITY, cur.frame, max(norm, float(ratio[i])),
        f"velocities beyond the model's limits: dof {i} at {cur.qvel[i]:.4g} (limit "
        f"{cfg.velocity_limit[i]:.4g}), normalised velocity norm {norm:.3g} > 1",
        {"kind": "velocity", "dof": i, "velocity": float(cur.qvel[i]),
         "limit": float(cfg.velocity_limit[i]), "normalised_norm": norm},
    ))
    return out


def _input_findings(cur: Snapshot, cfg: InstabilityConfig, sq_action: float,
                    sq_observation: float) -> list[Violation]:
    out = []
    for label, sq in (("action", sq_action), ("observation", sq_observation)):
        if not sq <= cfg.huge_sq:
            peak = math.sqrt(sq) if math.isfinite(sq) else sq
            out.append(Violation(
                INSTABILITY, cur.frame, _severity(peak, cfg.huge),
                f"non-finite or huge {label} (norm {peak:.4g}, limit {cfg.huge:.3g})",
                {"kind": label, "norm": peak, "limit": cfg.huge},
            ))
    return out


def instability(
    prev: Snapshot | None,
    cur: Snapshot,
    action: object,
    cfg: InstabilityConfig,
    observation: object = None,
    reward: object = None,
) -> list[Violation]:
    state = cur.flat[cfg.state]
    found: list[Violation] = []
    if not (state * state).dot(cfg.state_weight) <= 1.0:
        found = _state_findings(cur, cfg)
    huge_sq = cfg.huge_sq
    sq_action = square_norm(action)
    sq_observation = square_norm(observation)
    if not (sq_action <= huge_sq and sq_observation <= huge_sq):
        found += _input_findings(cur, cfg, sq_action, sq_observation)
    if reward is not None and not abs(reward) <= cfg.huge:  # type: ignore[arg-type]
        value = float(reward)  # type: ignore[arg-type]
        found.append(Violation(
            INSTABILITY, cur.frame, _severity(abs(value), cfg.huge),
            f"non-finite or huge reward {value!r} (limit {cfg.huge:.3g})",
            {"kind": "reward", "reward": value, "limit": cfg.huge},
        ))
    if prev is None:
        return found
    advanced = cur.time - prev.time
    error = abs(advanced - cfg.step_time)
    if error > cfg.time_tol:
        found.append(Violation(
            INSTABILITY, cur.frame, error / cfg.time_tol,
            f"simulated time advanced {advanced:.6g} s instead of {cfg.step_time:.6g} s: "
            "MuJoCo reset the state inside the step",
            {"kind": "auto_reset", "time_before": prev.time, "time_after": cur.time,
             "expected_step": cfg.step_time},
        ))
    if cur.warnings != prev.warnings:
        new = cur.warning_counts - prev.warning_counts
        raised = {WARN_NAMES[i]: int(new[i]) for i in BAD_STATE_WARNINGS if new[i] > 0}
        if raised:
            found.append(Violation(
                INSTABILITY, cur.frame, NONFINITE_SEVERITY,
                f"MuJoCo raised warnings {raised} in this step",
                {"kind": "warning", "warnings": raised},
            ))
    return found
