"""A run's choice of physics guard: checking an inline profile and a detector selection.

Pure checks on values (RunConfig's validators call them); building the guard and resolving a
run's profile (a path read once, a calibration done once) is in service/envs.py.
"""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from detectors import DETECTOR_ORDER, Profile
from service.errors import InvalidValue

FIELD = "guard_profile"
PROFILE_FIELDS = tuple(f.name for f in fields(Profile))
TEXT_FIELDS = ("model", "source")
SWITCH_FIELDS = tuple(f.name for f in fields(Profile) if f.type in ("bool", bool))
# Calibration runs in the process that creates the run (the API's, for the daemon).
MAX_CALIBRATE_STEPS = 100_000
MIN_CALIBRATE_STEPS = 10


def profile_fields(raw: dict[str, Any], field: str = FIELD) -> dict[str, Any]:
    """Every field of the Profile `raw` describes (defaults filled in), or InvalidValue naming
    `field.<name>` and the bad value."""
    for name in sorted(raw):
        if name not in PROFILE_FIELDS:
            raise InvalidValue(f"{field}.{name}", raw[name],
                               f"unknown profile field; known: {list(PROFILE_FIELDS)}")
    for name, value in raw.items():
        if name in TEXT_FIELDS and not isinstance(value, str):
            raise InvalidValue(f"{field}.{name}", value, "must be a string")
        if name == "calibration" and not isinstance(value, dict):
            raise InvalidValue(f"{field}.{name}", value, "must be an object")
        if name in SWITCH_FIELDS:
            if not isinstance(value, bool):
                raise InvalidValue(f"{field}.{name}", value, "must be true or false")
        elif isinstance(value, bool):
            raise InvalidValue(f"{field}.{name}", value, "must be a number, not a boolean")
        try:
            Profile(**{name: value})  # each field alone: the error names that field
        except (ValueError, TypeError) as exc:
            raise InvalidValue(f"{field}.{name}", value, str(exc)) from None
    return asdict(Profile(**raw))


def read_profile_file(path: str, field: str = FIELD) -> dict[str, Any]:
    """The profile in a JSON file (every field), read now; InvalidValue naming `field`."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise InvalidValue(field, path, f"cannot read the profile file: {exc}") from None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidValue(field, path, f"the profile file is not valid JSON: {exc}") from None
    if not isinstance(raw, dict):
        raise InvalidValue(field, path, "the profile file must hold a JSON object")
    return profile_fields(raw, field)


def with_source(profile: dict[str, Any], source: str) -> dict[str, Any]:
    return {**profile, "source": source}


def detector_selection(names: tuple[str, ...], field: str = "guard_detectors") -> tuple[str, ...]:
    """A non-empty set of known detector names, in causal order."""
    if not names:
        raise InvalidValue(field, names,
                           "name at least one detector (guard=false turns the guard off)")
    for name in names:
        if name not in DETECTOR_ORDER:
            raise InvalidValue(field, name,
                               f"unknown detector; known: {list(DETECTOR_ORDER)}")
    if len(set(names)) != len(names):
        raise InvalidValue(field, names, "names a detector twice")
    return tuple(d for d in DETECTOR_ORDER if d in names)


def check_calibrate_steps(steps: int) -> int:
    if 0 < steps < MIN_CALIBRATE_STEPS:
        raise InvalidValue("calibrate_steps", steps,
                           f"must be 0 (no calibration) or >= {MIN_CALIBRATE_STEPS}")
    return steps
