"""An ASGI middleware that refuses request bodies over max_body_bytes with 413, whether the
client announced the size (Content-Length) or streams it, before any handler reads it."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import from_service_error
from service.errors import BodyTooLarge

# A streamed body over the limit is read on (not kept) up to this many times the limit, so
# the 413 names its real size and a client that sends all before it reads gets the answer.
DRAIN_FACTOR = 16


class BodyLimit:
    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD"):
            await self.app(scope, receive, send)  # pollers' requests: no body to guard
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await from_service_error(BodyTooLarge(int(declared), self.limit))(scope, receive, send)
            return
        # read the body up front (it is small by construction) and replay it to the app
        chunks: list[bytes] = []
        size = 0
        more = True
        while more and size <= self.limit:
            msg = await receive()
            if msg["type"] != "http.request":
                break
            chunks.append(msg.get("body", b""))
            size += len(chunks[-1])
            more = msg.get("more_body", False)
        if size > self.limit:
            size, more = await self._drain(receive, size, more)
            await from_service_error(BodyTooLarge(size, self.limit, at_least=more))(
                scope, receive, send)
            return
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _drain(self, receive: Receive, size: int, more: bool) -> tuple[int, bool]:
        """Count the rest of an oversized body without keeping it; (size, more left)."""
        while more and size <= DRAIN_FACTOR * self.limit:
            msg = await receive()
            if msg["type"] != "http.request":
                return size, True
            size += len(msg.get("body", b""))
            more = msg.get("more_body", False)
        return size, more
