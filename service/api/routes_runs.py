"""/api/v1/runs: list, create, read, delete, and the controls (pause, resume, stop, restore).

Every SQLite query (the daemon's registry, the Run store) is synchronous, so no query runs on
the event loop: reads are plain `def` routes (FastAPI runs them in its thread pool), and the
controls, which await a worker's reply, do their queries through `run_in_threadpool`."""

from __future__ import annotations

import asyncio
from concurrent.futures import Future
from typing import Any

from fastapi import APIRouter, Path, Request, Response
from starlette.concurrency import run_in_threadpool

from service.api.deps import DaemonDep, Read, SettingsDep, ViewsDep, Write
from service.api.errors import ERROR_RESPONSES, JSON_BODY_RESPONSES
from service.api.etag import NOT_MODIFIED, json_response, tagged, tagged_body
from service.api.schemas import CreateRun, RestoreOut, RestoreRequest, RunList, RunOut
from service.env_files import confined_env_kwargs

COMMAND_TIMEOUT_S = 120.0
router = APIRouter(prefix="/api/v1/runs", tags=["runs"], responses=ERROR_RESPONSES)
RunId = Path(min_length=1, max_length=64, description="the run's id")


async def _await(result: Future[Any] | Any) -> Any:
    if isinstance(result, Future):
        return await asyncio.wait_for(asyncio.wrap_future(result), COMMAND_TIMEOUT_S)
    return result


@router.get("", response_model=RunList, dependencies=[Read], responses=NOT_MODIFIED)
def list_runs(request: Request, daemon: DaemonDep, views: ViewsDep) -> Response:
    runs = [views.get(rec.id) for rec in daemon.registry.all()
            if views.store.run_row(rec.id) is not None]
    return tagged(request, RunList(runs=runs))


@router.post("", response_model=RunOut, status_code=201, dependencies=[Write],
             responses=JSON_BODY_RESPONSES)
def create_run(body: CreateRun, daemon: DaemonDep, views: ViewsDep,
               settings: SettingsDep) -> Response:
    """Builds the env, the networks and the first checkpoint (in the thread pool)."""
    config = body.config()
    config = config.model_copy(update={
        "env_kwargs": confined_env_kwargs(config.env_kwargs, settings.scenes_dir)})
    run_id = daemon.create(config, body.total_frames)
    return json_response(views.get(run_id), status=201)


@router.get("/{run_id}", response_model=RunOut, dependencies=[Read], responses=NOT_MODIFIED)
def get_run(request: Request, views: ViewsDep, run_id: str = RunId) -> Response:
    return tagged_body(request, *views.body(run_id))


@router.delete("/{run_id}", status_code=204, dependencies=[Write])
def delete_run(daemon: DaemonDep, run_id: str = RunId) -> Response:
    """Forget a run that is not active and remove its rows and files from the store."""
    daemon.delete(run_id)
    return Response(status_code=204)


@router.post("/{run_id}/pause", response_model=RunOut, dependencies=[Write])
async def pause_run(daemon: DaemonDep, views: ViewsDep, run_id: str = RunId) -> Response:
    await _await(await run_in_threadpool(daemon.pause, run_id))
    return json_response(await run_in_threadpool(views.get, run_id))


@router.post("/{run_id}/resume", response_model=RunOut, dependencies=[Write])
async def resume_run(daemon: DaemonDep, views: ViewsDep, run_id: str = RunId) -> Response:
    await _await(await run_in_threadpool(daemon.resume, run_id))
    return json_response(await run_in_threadpool(views.get, run_id))


@router.post("/{run_id}/stop", response_model=RunOut, dependencies=[Write])
async def stop_run(daemon: DaemonDep, views: ViewsDep, run_id: str = RunId) -> Response:
    """Checkpoints the run and ends its worker; answers once it has stopped."""
    await _await(await run_in_threadpool(daemon.stop, run_id))
    return json_response(await run_in_threadpool(views.get, run_id))


@router.post("/{run_id}/restore", response_model=RestoreOut, dependencies=[Write],
             responses=JSON_BODY_RESPONSES)
async def restore_run(body: RestoreRequest, daemon: DaemonDep,
                      run_id: str = RunId) -> Response:
    """Bring the run's learning state back to before `frame` (a live run restores in its
    worker; a stopped one is opened here)."""
    await run_in_threadpool(daemon.record, run_id)  # 404 before any work
    report = await _await(await run_in_threadpool(daemon.restore, run_id, body.frame,
                                                  body.mode))
    return json_response(RestoreOut(**report))
