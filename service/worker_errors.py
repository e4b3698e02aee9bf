"""Errors of the daemon and its API, in the service's one hierarchy (service.errors): each
carries its HTTP status, the field and the value at fault."""

from __future__ import annotations

from typing import Any

from service.errors import Conflict, NotFound, SimguardError


class RunNotFound(NotFound):
    def __init__(self, run_id: str) -> None:
        super().__init__(f"run_id={run_id!r}: no such run")
        self.field, self.value = "run_id", run_id


class WrongState(Conflict):
    def __init__(self, run_id: str, state: str, action: str) -> None:
        super().__init__(f"run {run_id} is {state}: cannot {action}")
        self.field, self.value = "state", state


class TooMany(Conflict):
    def __init__(self, field: str, value: int, reason: str) -> None:
        super().__init__(f"{field}={value}: {reason}")
        self.field, self.value = field, value


class Unauthorized(SimguardError):
    http_status = 401

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.field, self.value = "authorization", None


class BodyTooLarge(SimguardError):
    http_status = 413

    def __init__(self, size: int, limit: int, at_least: bool = False) -> None:
        of = f"of more than {size} bytes (not read further)" if at_least else f"of {size} bytes"
        super().__init__(f"request body {of} exceeds the limit of {limit} bytes")
        self.field, self.value = "body", size


class RemoteError(SimguardError):
    """An error raised inside a run's worker process, carried back with its status."""

    def __init__(self, info: dict[str, Any]) -> None:
        super().__init__(str(info.get("message", "worker error")))
        self.http_status = int(info.get("status", 500))
        self.kind = str(info.get("kind", "Error"))
        self.field, self.value = info.get("field"), info.get("value")


def describe(exc: BaseException) -> dict[str, Any]:
    """A picklable, JSON-ready description of an error, for RemoteError on the other side."""
    value = getattr(exc, "value", None)
    if not isinstance(value, str | int | float | bool | type(None)):
        value = repr(value)
    return {"kind": type(exc).__name__, "message": str(exc), "field": getattr(exc, "field", None),
            "value": value, "status": getattr(exc, "http_status", 500)}
