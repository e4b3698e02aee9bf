"""The one error hierarchy of the service. Each class carries the HTTP status it maps to, so the
API translates errors in one place; messages always carry the offending values."""

from __future__ import annotations

from typing import Any


class SimguardError(Exception):
    """Base of every error the service raises on purpose."""

    http_status = 500


class InvalidValue(SimguardError, ValueError):
    """A value given by a caller (or produced by an env) that cannot be accepted."""

    http_status = 422

    def __init__(self, field: str, value: object, reason: str) -> None:
        super().__init__(f"{field}={value!r}: {reason}")
        self.field = field
        self.value = value


class InvalidFrame(InvalidValue):
    """A restore target in the future or older than what Storage retains."""

    http_status = 409

    def __init__(self, frame: int, reason: str, oldest: int | None = None,
                 newest: int | None = None) -> None:
        super().__init__("frame", frame, reason)
        self.frame = frame
        self.oldest = oldest
        self.newest = newest


class NotFound(SimguardError, LookupError):
    http_status = 404


class Conflict(SimguardError):
    """The request is valid but collides with the current state (e.g. a run already open)."""

    http_status = 409


class CorruptFile(SimguardError):
    """A stored file is missing, truncated or does not match its recorded checksum."""

    http_status = 500

    def __init__(self, path: object, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = str(path)


class CapsuleNotFound(NotFound):
    """No stored capsule for a violation (none kept, or the violation does not exist)."""

    def __init__(self, run_id: str, violation_id: int, reason: str) -> None:
        super().__init__(f"violation_id={violation_id!r} of run {run_id}: {reason}")
        self.field, self.value = "violation_id", violation_id


class RenderingUnavailable(SimguardError):
    """Rendering a capsule needs what this machine lacks (an optional extra, a GL backend)."""

    http_status = 503

    def __init__(self, reason: str) -> None:
        super().__init__(f"rendering is not available here: {reason}")
        self.field, self.value = "render", None


class UnsupportedMediaType(SimguardError):
    """A request body in a format the API does not read (it reads JSON only)."""

    http_status = 415

    def __init__(self, content_type: str | None) -> None:
        given = "no Content-Type" if content_type is None else f"Content-Type {content_type!r}"
        super().__init__(f"content-type={content_type!r}: a request body must be JSON, sent "
                         f"with 'Content-Type: application/json' (got {given})")
        self.field, self.value = "content-type", content_type


# --- the daemon and its API -------------------------------------------------------------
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
