"""A run's records, for pollers: metric samples, violations, checkpoints, restores. Plain `def`
routes: their SQLite queries are synchronous and run in FastAPI's thread pool, not on the
event loop."""

from __future__ import annotations

from dataclasses import asdict

from fastapi import APIRouter, Path, Query, Request, Response

from detectors import DETECTOR_ORDER
from service.api.deps import DaemonDep, Read, StoreDep
from service.api.errors import ERROR_RESPONSES
from service.api.etag import NOT_MODIFIED, tagged
from service.api.schemas import (
    MAX_INT,
    CheckpointList,
    CheckpointOut,
    MetricPoint,
    MetricSeries,
    RestoreList,
    RestoreOut,
    ViolationList,
    ViolationOut,
)
from service.errors import InvalidValue

router = APIRouter(prefix="/api/v1/runs/{run_id}", tags=["records"], dependencies=[Read],
                   responses={**ERROR_RESPONSES, **NOT_MODIFIED})
RunId = Path(min_length=1, max_length=64)
# what a violation's `detector` can be: the guard's detectors and the step loop's own check
DETECTOR_NAMES = (*DETECTOR_ORDER, "non_finite")


@router.get("/metrics", response_model=MetricSeries)
def metrics(request: Request, daemon: DaemonDep, run_id: str = RunId,
            since: int = Query(-1, ge=-1, le=MAX_INT,
                               description="only points with a frame above this"),
            limit: int = Query(2000, ge=1, le=10_000)) -> Response:
    """Time series (frame, episode return, loss, epsilon, fps), oldest first."""
    daemon.registry.require(run_id)
    points = [MetricPoint(**p) for p in daemon.registry.samples(run_id, since, limit)]
    nxt = points[-1].frame if points else since
    return tagged(request, MetricSeries(run_id=run_id, points=points, next_since=nxt))


@router.get("/violations", response_model=ViolationList)
def violations(request: Request, daemon: DaemonDep, store: StoreDep,
               run_id: str = RunId,
               since_id: int = Query(0, ge=0, le=MAX_INT),
               detector: str | None = Query(
                   None, min_length=1, max_length=64, description="only this detector's",
                   json_schema_extra={"enum": list(DETECTOR_NAMES)}),
               limit: int = Query(1000, ge=1, le=10_000)) -> Response:
    """Violation records with their evidence, by id (ascending)."""
    if detector is not None and detector not in DETECTOR_NAMES:
        raise InvalidValue("detector", detector,
                           f"no such detector; known: {', '.join(DETECTOR_NAMES)}")
    daemon.registry.require(run_id)
    rows = [ViolationOut(**v) for v in store.violations(run_id, since_id, detector, limit)]
    nxt = rows[-1].id if rows else since_id
    return tagged(request, ViolationList(run_id=run_id, violations=rows, next_since_id=nxt))


@router.get("/checkpoints", response_model=CheckpointList)
def checkpoints(request: Request, daemon: DaemonDep, store: StoreDep,
                run_id: str = RunId) -> Response:
    daemon.registry.require(run_id)
    rows = [CheckpointOut(frame=c["frame"], digest=c["digest"], bytes=c["bytes"],
                          reason=c["reason"], created=c["created"], replay_size=c["size"])
            for c in store.checkpoints(run_id)]
    return tagged(request, CheckpointList(run_id=run_id, checkpoints=rows))


@router.get("/restores", response_model=RestoreList)
def restores(request: Request, daemon: DaemonDep, store: StoreDep,
             run_id: str = RunId) -> Response:
    daemon.registry.require(run_id)
    rows = [RestoreOut(**asdict(r)) for r in store.restores(run_id)]
    return tagged(request, RestoreList(run_id=run_id, restores=rows))
