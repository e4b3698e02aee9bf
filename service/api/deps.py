"""Typed dependencies: the daemon, settings and store view built at start-up (app.state), and
bearer-token checks for mutations (and reads, when auth_reads is set).

All are `async def` on purpose: none of them blocks, and FastAPI would run a plain `def`
dependency in its thread pool, a thread hop per dependency per request."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.api.run_payload import RunViews
from service.api.store_queries import StoreView
from service.daemon.core import Daemon
from service.errors import Unauthorized
from service.settings import Settings

bearer = HTTPBearer(auto_error=False, description="SIMGUARD_API_TOKEN, when the daemon has one")


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_daemon(request: Request) -> Daemon:
    daemon: Daemon = request.app.state.daemon
    return daemon


async def get_views(request: Request) -> RunViews:
    views: RunViews = request.app.state.views
    return views


async def get_store(request: Request) -> StoreView:
    store: StoreView = request.app.state.store
    return store


SettingsDep = Annotated[Settings, Depends(get_settings)]
DaemonDep = Annotated[Daemon, Depends(get_daemon)]
StoreDep = Annotated[StoreView, Depends(get_store)]
ViewsDep = Annotated[RunViews, Depends(get_views)]
Credentials = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


def _check(settings: Settings, creds: HTTPAuthorizationCredentials | None) -> None:
    token = settings.token
    if token is None:
        return
    if creds is None:
        raise Unauthorized("this daemon needs 'Authorization: Bearer <token>'")
    if not secrets.compare_digest(creds.credentials.encode(), token.encode()):
        raise Unauthorized("wrong bearer token")


async def require_write(settings: SettingsDep, creds: Credentials) -> None:
    _check(settings, creds)


async def require_read(settings: SettingsDep, creds: Credentials) -> None:
    if settings.auth_reads:
        _check(settings, creds)


Write = Depends(require_write)
Read = Depends(require_read)
