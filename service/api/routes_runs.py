"""/api/v1/runs: list, create, read, delete, and the controls (pause, resume, stop, restore)."""

from __future__ import annotations

import asyncio
from concurrent.futures import Future
from typing import Any

from fastapi import APIRouter, Path, Request, Response
from starlette.concurrency import run_in_threadpool

from service.api.deps import DaemonDep, Read, ViewsDep, Write
from service.api.errors import ERROR_RESPONSES
from service.api.etag import NOT_MODIFIED, json_response, tagged, tagged_body
from service.api.schemas import CreateRun, RestoreOut, RestoreRequest, RunList, RunOut

COMMAND_TIMEOUT_S = 120.0
router = APIRouter(prefix="/api/v1/runs", tags=["runs"], responses=ERROR_RESPONSES)
RunId = Path(min_length=1, max_length=64, description="the run's id")


async def _await(result: Future[Any] | Any) -> Any:
    if isinstance(result, Future):
        return await asyncio.wait_for(asyncio.wrap_future(result), COMMAND_TIMEOUT_S)
    return result


@router.get("", response_model=RunList, dependencies=[Read], responses=NOT_MODIFIED)
async def list_runs(request: Request, daemon: DaemonDep, views: ViewsDep) -> Response:
    runs = [views.get(rec.id) for rec in daemon.registry.all()
            if views.store.run_row(rec.id) is not None]
    return tagged(request, RunList(runs=runs))


@router.post("", response_model=RunOut, status_code=201, dependencies=[Write])
async def create_run(body: CreateRun, daemon: DaemonDep, views: ViewsDep) -> Response:
    # building the env, networks and first checkpoint takes a while: off the event loop
    run_id = await run_in_threadpool(daemon.create, body.config(), body.total_frames)
    return json_response(views.get(run_id), status=201)


@router.get("/{run_id}", response_model=RunOut, dependencies=[Read], responses=NOT_MODIFIED)
async def get_run(request: Request, views: ViewsDep, run_id: str = RunId) -> Response:
    return tagged_body(request, *views.body(run_id))


@router.delete("/{run_id}", status_code=204, dependencies=[Write])
async def delete_run(daemon: DaemonDep, run_id: str = RunId) -> Response:
    """Forget a run that is not active and remove its rows and files from the store."""
    await run_in_threadpool(daemon.delete, run_id)
    return Response(status_code=204)


@router.post("/{run_id}/pause", response_model=RunOut, dependencies=[Write])
async def pause_run(daemon: DaemonDep, views: ViewsDep, run_id: str = RunId) -> Response:
    await _await(daemon.pause(run_id))
    return json_response(views.get(run_id))


@router.post("/{run_id}/resume", response_model=RunOut, dependencies=[Write])
async def resume_run(daemon: DaemonDep, views: ViewsDep, run_id: str = RunId) -> Response:
    await _await(daemon.resume(run_id))
    return json_response(views.get(run_id))


@router.post("/{run_id}/stop", response_model=RunOut, dependencies=[Write])
async def stop_run(daemon: DaemonDep, views: ViewsDep, run_id: str = RunId) -> Response:
    """Checkpoints the run and ends its worker; answers once it has stopped."""
    await _await(daemon.stop(run_id))
    return json_response(views.get(run_id))


@router.post("/{run_id}/restore", response_model=RestoreOut, dependencies=[Write])
async def restore_run(body: RestoreRequest, daemon: DaemonDep,
                      run_id: str = RunId) -> Response:
    """Bring the run's learning state back to before `frame` (a live run restores in its
    worker; a stopped one is opened here)."""
    daemon.record(run_id)  # 404 before any work
    report = await _await(await run_in_threadpool(daemon.restore, run_id, body.frame,
                                                  body.mode))
    return json_response(RestoreOut(**report))
