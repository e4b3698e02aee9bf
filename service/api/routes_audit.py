"""/api/v1/runs/{id}/audit: start a retroactive audit (an async job in its own process, see
service/audit/jobs.py) and follow it."""

from __future__ import annotations

from fastapi import APIRouter, Path, Response
from starlette.concurrency import run_in_threadpool

from service.api.deps import DaemonDep, Read, Write
from service.api.errors import ERROR_RESPONSES, JSON_BODY_RESPONSES
from service.api.etag import json_response
from service.api.schemas import AuditJobOut, AuditRequest, ErrorBody
from service.audit.jobs import AuditJob
from service.audit.options import AuditOptions

router = APIRouter(prefix="/api/v1/runs", tags=["audit"], responses=ERROR_RESPONSES)
RunId = Path(min_length=1, max_length=64, description="the run's id")
JobId = Path(ge=1, description="the audit job's id")


def job_out(job: AuditJob) -> AuditJobOut:
    report, error = job.report, job.error
    return AuditJobOut(
        id=job.id, run_id=job.run_id, state=job.state, action=job.options.action,  # type: ignore[arg-type]
        frames_done=job.frames_done, frames_total=job.frames_total,
        violations_found=None if report is None else report["new_violations"],
        divergence=None if report is None else report["divergence"],
        started=job.started, finished=job.finished,
        result=report,  # type: ignore[arg-type]
        error=None if error is None else ErrorBody(
            status=int(error.get("status", 500)), error=str(error.get("kind", "Error")),
            message=str(error.get("message", "")), field=error.get("field"),
            value=error.get("value")))


@router.post("/{run_id}/audit", response_model=AuditJobOut, status_code=202,
             dependencies=[Write], responses=JSON_BODY_RESPONSES)
async def start_audit(body: AuditRequest, daemon: DaemonDep, run_id: str = RunId) -> Response:
    """Re-simulate the run's stored history and check it with the current detectors (and
    roll back or repair); answers at once with the job to poll. The run must have no worker
    (stop it first)."""
    options = AuditOptions(from_frame=body.from_frame, profile=body.profile,
                           detectors=None if body.detectors is None else tuple(body.detectors),
                           action=body.action)
    job = await run_in_threadpool(daemon.audits.start, run_id, options)
    return json_response(job_out(job), status=202)


@router.get("/{run_id}/audits/{job_id}", response_model=AuditJobOut, dependencies=[Read])
def get_audit(daemon: DaemonDep, run_id: str = RunId, job_id: int = JobId) -> Response:
    """The job's state, frames done of total, and once done the violations found, the
    divergence (if any) and the whole result."""
    return json_response(job_out(daemon.audits.get(run_id, job_id)))
