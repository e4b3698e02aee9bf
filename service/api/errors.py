"""The one place errors become HTTP responses: the service's error hierarchy (each class knows
its status), request validation and unknown routes, all as an ErrorBody naming field and value."""

from __future__ import annotations

import logging
import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException
from starlette.routing import compile_path

from service.api.schemas import ErrorBody
from service.errors import InvalidValue, SimguardError

log = logging.getLogger("simguard.api")
FIELD_IN_MESSAGE = re.compile(r"\b([a-z_][a-z0-9_]*)=")
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorBody, "description": text} for code, text in (
        (401, "missing or wrong bearer token"), (404, "unknown run"),
        (409, "wrong state, or a frame that cannot be restored"),
        (413, "request body too large"), (422, "invalid input"))}
JSON_BODY_RESPONSES: dict[int | str, dict[str, Any]] = {
    415: {"model": ErrorBody, "description": "the body is not sent as application/json"}}


def _jsonable(value: Any) -> Any:
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return repr(value)


def respond(status: int, kind: str, message: str, field: str | None = None, value: Any = None,
            errors: list[dict[str, Any]] | None = None,
            headers: dict[str, str] | None = None) -> JSONResponse:
    body = ErrorBody(status=status, error=kind, message=message, field=field,
                     value=_jsonable(value), errors=errors or [])
    return JSONResponse(body.model_dump(mode="json"), status_code=status, headers=headers)


def from_service_error(exc: SimguardError) -> JSONResponse:
    status = int(exc.http_status)
    if status >= 500:
        log.error("internal error: %s", exc, exc_info=exc)
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    return respond(status, getattr(exc, "kind", type(exc).__name__), str(exc),
                   getattr(exc, "field", None),
                   getattr(exc, "value", None), headers=headers)


def _validation(errors: list[Any], body: Any = None) -> JSONResponse:
    details: list[dict[str, Any]] = []
    for e in errors:
        loc = [str(p) for p in e.get("loc", ()) if p not in ("body", "query", "path")]
        msg = str(e.get("msg", ""))
        field = ".".join(loc) if loc else None
        value = e.get("input")
        cause = (e.get("ctx") or {}).get("error")
        if isinstance(cause, InvalidValue):  # a validator of ours named the field and value
            field, value = cause.field, cause.value
        elif e.get("type") == "json_invalid":
            field, value = "body", None
        elif field is None:  # a model-level check names its field in its message
            m = FIELD_IN_MESSAGE.search(msg)
            field = m.group(1) if m else "body"
            value = body.get(field) if isinstance(body, dict) and m else None
        details.append({"field": field, "message": msg, "value": _jsonable(value)})
    first = details[0] if details else {"field": "body", "message": "invalid", "value": None}
    return respond(422, "InvalidValue", f"{first['field']}: {first['message']}",
                   first["field"], first["value"], errors=details)


def install(app: FastAPI) -> None:
    @app.exception_handler(SimguardError)
    async def _service(_: Request, exc: SimguardError) -> JSONResponse:
        return from_service_error(exc)

    @app.exception_handler(RequestValidationError)
    async def _request(_: Request, exc: RequestValidationError) -> JSONResponse:
        return _validation(list(exc.errors()), getattr(exc, "body", None))

    @app.exception_handler(ValidationError)
    async def _model(_: Request, exc: ValidationError) -> JSONResponse:
        return _validation(list(exc.errors()))

    @app.exception_handler(HTTPException)
    async def _http(request: Request, exc: HTTPException) -> JSONResponse:
        if exc.status_code == 400:  # a body FastAPI could not even decode: invalid input
            return respond(422, "InvalidValue", f"body: {exc.detail}", "body")
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # every method of the path, not only the first route's
            headers["Allow"] = ", ".join(_allowed(request))
        return respond(exc.status_code, "HTTPError", str(exc.detail), headers=headers or None)


def _allowed(request: Request) -> list[str]:
    """The methods the schema documents for the request's path."""
    for template, ops in request.app.openapi()["paths"].items():
        if compile_path(template)[0].match(request.url.path):
            return sorted(m.upper() for m in ops)
    return []
