"""The one error hierarchy of the service. Each class carries the HTTP status it maps to, so the
API translates errors in one place; messages always carry the offending values."""

from __future__ import annotations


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


class UnsupportedMediaType(SimguardError):
    """A request body in a format the API does not read (it reads JSON only)."""

    http_status = 415

    def __init__(self, content_type: str | None) -> None:
        given = "no Content-Type" if content_type is None else f"Content-Type {content_type!r}"
        super().__init__(f"content-type={content_type!r}: a request body must be JSON, sent "
                         f"with 'Content-Type: application/json' (got {given})")
        self.field, self.value = "content-type", content_type
