"""The FastAPI app: `create_app(settings)` wires the daemon (started and stopped with the app),
the routes, the one error mapping, the body limit and the dashboard."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from service.api import (
    errors,
    routes_audit,
    routes_capsules,
    routes_ops,
    routes_records,
    routes_runs,
)
from service.api.body_limit import BodyLimit
from service.api.content_type import RequireJson
from service.api.run_payload import RunViews
from service.api.store_queries import StoreView
from service.daemon.core import Daemon, default_config
from service.data_lock import DataLock
from service.executor.base import Executor
from service.settings import Settings

DASHBOARD = Path(__file__).resolve().parent.parent / "dashboard"
log = logging.getLogger("simguard.api")


def create_app(settings: Settings, start_daemon: bool = True,
               data_lock: DataLock | None = None, executor: Executor | None = None) -> FastAPI:
    """`start_daemon=False` builds the app for its schema only (`simguard openapi`).
    `data_lock`: the data directory's lock, already held (`simguard serve`); without it the
    app takes the lock itself at start-up (DataDirBusy when another process holds it).
    `executor`: where the daemon's runs train, already connected (`simguard serve`); without
    it the daemon opens the one the settings name."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # in-process (a TestClient): no server, so no port to name
        lock = data_lock or DataLock.acquire(Path(settings.data_dir), "simguard app")
        try:
            daemon = Daemon(settings, executor)
            app.state.daemon = daemon
            app.state.store = StoreView(settings.store)
            app.state.views = RunViews(daemon, app.state.store)
            daemon.start()
            try:
                if settings.default_run_env and not daemon.registry.all():
                    run_id = daemon.create(default_config(settings.default_run_env,
                                                          settings.default_run_frames),
                                           settings.default_run_frames)
                    log.info("default run %s (%s) created", run_id, settings.default_run_env,
                             extra={"run": run_id, "event": "default_run"})
                yield
            finally:
                daemon.shutdown()
        finally:
            if lock is not data_lock:
                lock.release()

    app = FastAPI(title="simguard", version="1", lifespan=lifespan if start_daemon else None,
                  description="Physics-anomaly guard and auto-rollback for RL training: runs, "
                              "violations, restores, checkpoints, metrics.")
    app.state.settings = settings
    errors.install(app)
    app.include_router(routes_ops.router)
    app.include_router(routes_runs.router)
    app.include_router(routes_records.router)
    app.include_router(routes_audit.router)
    app.include_router(routes_capsules.router)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(RequireJson)  # outermost: refuses a non-JSON body before reading it
    app.mount("/static", StaticFiles(directory=DASHBOARD), name="static")

    @app.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        return FileResponse(DASHBOARD / "index.html")

    return app
