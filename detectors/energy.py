"""energy: total mechanical energy rising by more than the actuators' work allows.

residual r = dE - W, with W the work of the actuator forces along the actuator lengths. Energy
that the model loses (damping, friction, contacts) makes r negative, so the check is one-sided:
r <= tol. Both E and the actuator state come from MjData as mj_step leaves them (the start of
the last substep), so the balance covers one consistent interval without an extra mj_forward.
"""

from __future__ import annotations

from dataclasses import dataclass

from detectors.findings import ENERGY, Violation
from detectors.profile import Profile
from detectors.snapshot import RK4, ModelFacts, Snapshot


@dataclass(frozen=True)
class EnergyConfig:
    tol_j: float
    reset_tol_j: float
    # Share of the interval driven by the previous step's forces. With Euler-type integrators
    # the stale values lag one substep, so one of frame_skip substeps used the old control;
    # RK4 leaves them at its last stage, at the end of the step (measured: the residual's tail
    # is 2-20x tighter with these weights than with either one for all models).
    carry_weight: float

    @classmethod
    def build(cls, facts: ModelFacts, profile: Profile) -> EnergyConfig:
        tol, reset = profile.energy_tolerances(facts)
        weight = 0.0 if facts.integrator == RK4 else 1.0 / facts.frame_skip
        return cls(tol, reset, weight)


def energy_residual(prev: Snapshot, cur: Snapshot, cfg: EnergyConfig) -> tuple[float, float]:
    """(residual r, actuator work W) in J for the step prev -> cur."""
    dl = cur.actuator_length - prev.actuator_length
    force = cur.actuator_force
    if not prev.after_reset:  # a reset snapshot has zero force: the whole interval is new
        force = force + cfg.carry_weight * (prev.actuator_force - force)
    work = float(force @ dl)
    return cur.energy - prev.energy - work, work


def energy(
    prev: Snapshot | None, cur: Snapshot, action: object, cfg: EnergyConfig
) -> list[Violation]:
    if prev is None:
        return []
    residual, work = energy_residual(prev, cur, cfg)
    tol = cfg.reset_tol_j if prev.after_reset else cfg.tol_j
    if not residual > tol:
        return []
    return [Violation(
        detector=ENERGY,
        frame=cur.frame,
        severity=residual / tol,
        message=(f"energy rose {cur.energy - prev.energy:+.3f} J with actuator work "
                 f"{work:+.3f} J: residual {residual:+.3f} J > tolerance {tol:.3f} J"
                 + (" (first step after reset)" if prev.after_reset else "")),
        evidence={"energy_before_j": prev.energy, "energy_after_j": cur.energy,
                  "actuator_work_j": work, "residual_j": residual, "tolerance_j": tol,
                  "after_reset": prev.after_reset},
    )]
