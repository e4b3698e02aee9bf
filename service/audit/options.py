"""AuditOptions: what an audit checks and does, validated once (the CLI, the API and Python
share it). Light on purpose: the daemon's process validates a request without importing the
audit (and torch)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from service.errors import InvalidValue
from service.guard_profile import detector_selection, profile_fields

AuditAction = Literal["none", "rollback", "repair"]


class AuditOptions(BaseModel):
    """What an audit checks and what it does about it. `profile`: a detectors.Profile as a
    dict, or a path to a profile JSON file (default: the run's profile, or the shipped one
    when the run had no guard); `detectors`: a subset of detectors.DETECTOR_ORDER (default:
    all); `from_frame`: audit the frames from here on."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    from_frame: int = Field(default=0, ge=0)
    profile: dict[str, Any] | str | None = None
    detectors: tuple[str, ...] | None = None
    action: AuditAction = "none"

    @field_validator("profile")
    @classmethod
    def _profile(cls, value: dict[str, Any] | str | None) -> dict[str, Any] | str | None:
        if isinstance(value, dict):
            return profile_fields(value, "profile")
        if isinstance(value, str) and not value.strip():
            raise InvalidValue("profile", value, "a path must not be empty")
        return value

    @field_validator("detectors")
    @classmethod
    def _detectors(cls, names: tuple[str, ...] | None) -> tuple[str, ...] | None:
        return None if names is None else detector_selection(names, "detectors")
