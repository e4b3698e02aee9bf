"""Thresholds: defaults derived from the model, optionally replaced by a calibrated profile."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from detectors.model_facts import ModelFacts

# Depth limits as multiples of the pair's size (detectors/penetration.py: pair_sizes). Solids
# flip through each other at 1.0; a clean fast bounce off a thin wall measured 0.75.
DEFAULT_GROUND_SCALE = 1.5
DEFAULT_SOLID_SCALE = 0.9
DEFAULT_SELF_SCALE = 0.9
DEFAULT_PENETRATION_FLOOR_M = 0.005
# Soft contacts sink about (approach speed) x (contact time constant) before they push back:
# a critically damped spring stopping a body from speed v reaches v * tau / e. 3 m/s at
# MuJoCo's default 20 ms allows 60 mm, the deepest clean contact measured on the gymnasium
# locomotion models (HalfCheetah 61 mm, Ant 57 mm) and on contact-rich robots under random
# actions (legged self-contacts 29-43 mm, feet 28-39 mm); teleports reach 150-580 mm. In
# metres per second: a model in other units (gravity tells) gets it converted.
DEFAULT_SOFT_SPEED = 3.0
DEFAULT_HUGE = 1e8
# Default energy tolerance: 1 J plus the work of lifting what moves (bodies not welded to the
# world) by 5 cm. Generous for most models; a calibrated profile replaces it (see README: a
# model whose contacts or joint limits store energy, such as Ant, needs calibration).
DEFAULT_ENERGY_FLOOR_J = 1.0
# Where every force's work is metered (detectors/energy.py: exact), the residual is the
# integrator's error alone: a gram-scale body's kick is then visible too.
ENERGY_FLOOR_EXACT_J = 0.01
DEFAULT_ENERGY_LIFT_M = 0.05
DEFAULT_RESET_FACTOR = 10.0
# Kinematic consistency: displacement no velocity explains, beyond the integrator's slack.
# Semi-implicit Euler leaves 1e-15; a thousandth of the model's size or a milliradian is far
# above rounding and far below any teleport worth the name.
DEFAULT_KINEMATICS_TOL_SIZE = 1e-3
DEFAULT_KINEMATICS_TOL_RAD = 1e-3


@dataclass(frozen=True)
class Profile:
    """Per-model thresholds, JSON round-trippable. `None` fields mean: derive from the model."""

    model: str = ""
    source: str = "default"
    penetration_floor_m: float = DEFAULT_PENETRATION_FLOOR_M
    penetration_ground_scale: float = DEFAULT_GROUND_SCALE
    penetration_solid_scale: float = DEFAULT_SOLID_SCALE
    penetration_self_scale: float = DEFAULT_SELF_SCALE
    penetration_soft_speed: float = DEFAULT_SOFT_SPEED
    energy_tol_j: float | None = None
    energy_reset_tol_j: float | None = None
    tunnelling_sink_scale: float = 1.0
    # Crossings between geoms of one kinematic tree (a limb through a limb). Off by default:
    # soft self-contacts on contact-rich models let thin parts pass each other in clean
    # running (a fly's antenna through its wing membrane, a dog's tail through its leg), and
    # what an agent exploits is the world it moves in, not its own body.
    tunnelling_self: bool = False
    kinematics_tol_size: float = DEFAULT_KINEMATICS_TOL_SIZE
    kinematics_tol_rad: float = DEFAULT_KINEMATICS_TOL_RAD
    huge: float = DEFAULT_HUGE
    velocity_scale: float = 1.0
    calibration: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.tunnelling_self, bool):
            raise ValueError(f"Profile.tunnelling_self must be true or false, got "
                             f"{self.tunnelling_self!r}")
        for name in ("penetration_floor_m", "penetration_ground_scale",
                     "penetration_solid_scale", "penetration_self_scale",
                     "penetration_soft_speed",
                     "huge", "velocity_scale", "energy_tol_j", "energy_reset_tol_j",
                     "tunnelling_sink_scale", "kinematics_tol_size", "kinematics_tol_rad"):
            value = getattr(self, name)
            if value is None and name.startswith("energy"):
                continue
            if isinstance(value, bool) or not (
                    isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"Profile.{name} must be a finite number > 0, got {value!r}")

    def energy_tolerances(self, facts: ModelFacts, exact: bool = False) -> tuple[float, float]:
        """(tolerance for an ordinary step, tolerance for the first step after a reset), J.
        `exact`: the work of every force is metered (see detectors/energy.py)."""
        tol = self.energy_tol_j
        if tol is None:
            # without gravity the lift is a scale still: Earth's, in the model's units
            gravity = facts.gravity or 9.80665 * facts.units_per_metre
            tol = (ENERGY_FLOOR_EXACT_J if exact else DEFAULT_ENERGY_FLOOR_J) + (
                facts.moving_mass * gravity * DEFAULT_ENERGY_LIFT_M)
        reset = self.energy_reset_tol_j
        if reset is None:
            reset = DEFAULT_RESET_FACTOR * tol
        return tol, max(reset, tol)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str, origin: str = "<string>") -> Profile:
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"profile {origin} is not valid JSON: {exc}") from exc
        if not isinstance(raw, dict):
            raise ValueError(f"profile {origin} must be a JSON object, got {type(raw).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ValueError(f"profile {origin} has unknown fields {unknown}")
        return cls(**raw)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(self.to_json() + "\n")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Profile:
        path = Path(path)
        return cls.from_json(path.read_text(), origin=str(path))


def profile_file_name(env_id: str) -> str:
    return env_id.replace("/", "__") + ".json"


def shipped_profile(env_id: str | None) -> Profile | None:
    """The calibrated profile shipped for a known env id, or None."""
    if not env_id:
        return None
    resource = resources.files("detectors") / "profiles" / profile_file_name(env_id)
    if not resource.is_file():
        return None
    return Profile.from_json(resource.read_text(), origin=f"detectors/profiles/{resource.name}")


def shipped_profiles() -> dict[str, Profile]:
    out = {}
    for item in (resources.files("detectors") / "profiles").iterdir():
        if item.name.endswith(".json"):
            prof = Profile.from_json(item.read_text(), origin=item.name)
            out[prof.model] = prof
    return out
