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
DEFAULT_HUGE = 1e8
# Default energy tolerance: 1 J plus the work of lifting the whole model by 5 cm. Generous for
# most models; a calibrated profile replaces it (see README: a model whose contacts or joint
# limits store energy, such as Ant, needs calibration).
DEFAULT_ENERGY_FLOOR_J = 1.0
DEFAULT_ENERGY_LIFT_M = 0.05
DEFAULT_RESET_FACTOR = 10.0


@dataclass(frozen=True)
class Profile:
    """Per-model thresholds, JSON round-trippable. `None` fields mean: derive from the model."""

    model: str = ""
    source: str = "default"
    penetration_floor_m: float = DEFAULT_PENETRATION_FLOOR_M
    penetration_ground_scale: float = DEFAULT_GROUND_SCALE
    penetration_solid_scale: float = DEFAULT_SOLID_SCALE
    penetration_self_scale: float = DEFAULT_SELF_SCALE
    energy_tol_j: float | None = None
    energy_reset_tol_j: float | None = None
    tunnelling_sink_scale: float = 1.0
    huge: float = DEFAULT_HUGE
    velocity_scale: float = 1.0
    calibration: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("penetration_floor_m", "penetration_ground_scale",
                     "penetration_solid_scale", "penetration_self_scale",
                     "huge", "velocity_scale", "energy_tol_j", "energy_reset_tol_j",
                     "tunnelling_sink_scale"):
            value = getattr(self, name)
            if value is None and name.startswith("energy"):
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"Profile.{name} must be a finite number > 0, got {value!r}")

    def energy_tolerances(self, facts: ModelFacts) -> tuple[float, float]:
        """(tolerance for an ordinary step, tolerance for the first step after a reset), J."""
        tol = self.energy_tol_j
        if tol is None:
            tol = DEFAULT_ENERGY_FLOOR_J + facts.total_mass * facts.gravity * DEFAULT_ENERGY_LIFT_M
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
