"""The Violation record: what a detector reports when a transition was physically implausible."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

PENETRATION = "penetration"
ENERGY = "energy"
TUNNELLING = "tunnelling"
INSTABILITY = "instability"
KINEMATICS = "kinematics"

# Causal order: a blow-up makes every other reading meaningless; a body put somewhere no
# velocity took it is the cause of the overlap it lands in; a body driven into the floor is the
# cause of the energy it gains. The guard reports violations in this order, so the first
# record of a step names the most fundamental failure.
DETECTOR_ORDER: tuple[str, ...] = (INSTABILITY, KINEMATICS, PENETRATION, TUNNELLING, ENERGY)


def _jsonable(value: Any) -> Any:
    """Turn numpy scalars/arrays and non-finite floats into plain JSON values."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        # JSON has no NaN/Inf; keep the information as a string instead of losing it.
        return value if math.isfinite(value) else repr(value)
    return str(value)


@dataclass(frozen=True, slots=True)
class Violation:
    """One physics-plausibility finding for one env step.

    `severity` is measured / threshold and is always > 1 for a reported violation (infinite
    for NaN). `evidence` holds the values behind the decision and is JSON-serialisable.
    """

    detector: str
    frame: int
    severity: float
    message: str
    evidence: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.detector:
            raise ValueError(f"Violation.detector must be a non-empty name, got {self.detector!r}")
        if not self.severity > 1.0:
            raise ValueError(
                f"Violation.severity must be > 1 (measured/threshold), got {self.severity!r} "
                f"for detector {self.detector!r}"
            )
        object.__setattr__(self, "evidence", _jsonable(self.evidence))

    def to_dict(self) -> dict[str, Any]:
        return {
            "detector": self.detector,
            "frame": self.frame,
            "severity": _jsonable(float(self.severity)),
            "message": self.message,
            "evidence": self.evidence,
        }

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> Violation:
        severity = raw["severity"]
        return cls(
            detector=str(raw["detector"]),
            frame=int(raw["frame"]),
            severity=float(severity),
            message=str(raw["message"]),
            evidence=dict(raw.get("evidence", {})),
        )
