"""An ASGI middleware that answers 415 to a request that carries a body without
`Content-Type: application/json` (or a `+json` type): the API reads JSON only, and FastAPI
would otherwise validate the raw bytes and answer a 422 that does not say why."""

from __future__ import annotations

from starlette.types import ASGIApp, Receive, Scope, Send

from service.api.errors import from_service_error
from service.errors import UnsupportedMediaType


def is_json(content_type: str) -> bool:
    media = content_type.split(";", 1)[0].strip().lower()
    kind, _, sub = media.partition("/")
    return kind == "application" and (sub == "json" or sub.endswith("+json"))


def has_body(headers: dict[bytes, bytes]) -> bool:
    length = headers.get(b"content-length")
    if length is not None:
        return length.strip() not in (b"", b"0")
    return b"transfer-encoding" in headers  # chunked: a body of unknown length follows


class RequireJson:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in ("GET", "HEAD", "OPTIONS"):
            headers = dict(scope["headers"])
            raw = headers.get(b"content-type")
            given = None if raw is None else raw.decode("latin-1")
            if has_body(headers) and (given is None or not is_json(given)):
                await from_service_error(UnsupportedMediaType(given))(scope, receive, send)
                return
        await self.app(scope, receive, send)
