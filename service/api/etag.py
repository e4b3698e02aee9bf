"""JSON responses of GETs with an ETag over their body; If-None-Match that matches gets 304,
so a poller pays only for the hash when nothing changed."""

from __future__ import annotations

import hashlib

from fastapi import Request, Response
from pydantic import BaseModel

NOT_MODIFIED = {304: {"description": "not modified since the ETag given in If-None-Match"}}


def json_response(model: BaseModel, status: int = 200) -> Response:
    # pydantic writes NaN and infinities as null; JSON has neither
    return Response(model.model_dump_json(), status_code=status, media_type="application/json")


def etag_of(body: bytes) -> str:
    return '"' + hashlib.blake2b(body, digest_size=16).hexdigest() + '"'


def tagged(request: Request, model: BaseModel) -> Response:
    body = model.model_dump_json().encode()
    return tagged_body(request, body, etag_of(body))


def tagged_body(request: Request, body: bytes, tag: str) -> Response:
    given = request.headers.get("if-none-match", "")
    if tag in {t.strip().removeprefix("W/") for t in given.split(",")} or given.strip() == "*":
        return Response(status_code=304, headers={"ETag": tag})
    return Response(body, media_type="application/json",
                    headers={"ETag": tag, "Cache-Control": "no-cache"})
