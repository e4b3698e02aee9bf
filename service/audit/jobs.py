"""Audits outside a run's worker: `simguard audit` in its own process, and the daemon's async
audit jobs (POST /api/v1/runs/{id}/audit).

A daemon job audits a run that has no worker (stopped, finished, failed: a running or paused
run's worker holds it, so it is stopped first). The daemon holds the run for the job (no worker
may start it meanwhile) and runs the audit in a spawned process of its own, so the daemon's
process never imports the audit (and torch); the process reports progress through a pipe.
Jobs live in the daemon's memory: a restarted daemon forgets them (their effects, a rollback's
restore or a repair's checkpoint, are in the store).
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from service.audit.options import AuditOptions
from service.daemon.registry import Registry
from service.errors import NotFound, WrongState, describe
from service.storage.location import StoreLocation, as_location

if TYPE_CHECKING:
    from collections.abc import Callable

    from service.audit.check import AuditReport
    from service.daemon.core import Daemon

log = logging.getLogger("simguard.audit")


def _follow_rollback(registry: Registry, run_id: str, report: dict[str, Any]) -> None:
    """A rollback moved the run back: its curve and frame follow (as after a restore)."""
    if report["action"] != "rollback" or report["result"] is None:
        return
    frame = int(report["result"]["frame_after"])
    registry.truncate_samples(run_id, frame)
    registry.set_status(run_id, {**registry.get(run_id).status, "frame": frame})


def audit_report(data_dir: StoreLocation | Path, run_id: str, options: AuditOptions,
                 progress: Callable[[int, int], None] | None = None,
                 torch_threads: int = 1) -> AuditReport:
    """`simguard audit` (the caller holds the data directory's lock, so no daemon runs)."""
    from service.audit.act import audit_stored_run
    from service.errors import RunNotFound

    report = audit_stored_run(data_dir, run_id, options, progress, torch_threads)
    if as_location(data_dir).daemon_exists():
        registry = Registry(data_dir)
        try:
            registry.require(run_id)
            _follow_rollback(registry, run_id, report.to_dict())
        except RunNotFound:
            pass  # a run the daemon does not know: its store alone
        finally:
            registry.close()
    return report


def job_main(data_dir: str, database: str | None, run_id: str, options_json: str,
             torch_threads: int, conn: Connection) -> None:
    """The audit process: progress messages, then one `done` (the report) or `error`."""
    last = [0.0]

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= 0.2 or done == total:
            last[0] = now
            conn.send({"type": "progress", "done": done, "total": total})

    try:
        from service.audit.act import audit_stored_run

        report = audit_stored_run(StoreLocation(Path(data_dir), database), run_id,
                                  AuditOptions.model_validate_json(options_json), progress,
                                  torch_threads)
        conn.send({"type": "done", "report": report.to_dict()})
    except Exception as exc:  # reported to the job, which fails with it
        conn.send({"type": "error", "error": describe(exc)})
    finally:
        conn.close()


@dataclass
class AuditJob:
    id: int
    run_id: str
    options: AuditOptions
    state: str = "running"  # running, done, failed
    frames_done: int = 0
    frames_total: int = 0
    started: float = field(default_factory=time.time)
    finished: float | None = None
    report: dict[str, Any] | None = None
    error: dict[str, Any] | None = None


class JobNotFound(NotFound):
    def __init__(self, run_id: str, job_id: int) -> None:
        super().__init__(f"job={job_id!r}: run {run_id} has no such audit job")
        self.field, self.value = "job", job_id


class AuditJobs:
    """The daemon's audit jobs, by id."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self.jobs: dict[int, AuditJob] = {}
        self._ids = itertools.count(1)

    def start(self, run_id: str, options: AuditOptions) -> AuditJob:
        d = self.daemon
        with d.lock:
            rec = d.registry.get(run_id)
            if run_id in d.workers or run_id in d.busy or rec.state == "pending":
                raise WrongState(run_id, rec.state, "audit (stop it first: its worker holds "
                                 "it)" if run_id in d.workers else "audit (it is busy)")
            d.busy.add(run_id)
            job = AuditJob(next(self._ids), run_id, options)
            self.jobs[job.id] = job
        try:
            parent, child = d.ctx.Pipe(duplex=False)
            proc = d.ctx.Process(target=job_main, name=f"simguard-audit-{run_id}", args=(
                str(d.data_dir), d.settings.database, run_id, options.model_dump_json(),
                d.settings.fixed_torch_threads, child))
            proc.start()
            child.close()
        except BaseException:
            with d.lock:
                d.busy.discard(run_id)
                self.jobs.pop(job.id, None)
            raise
        log.info("audit job %d started (%s)", job.id, options.action,
                 extra={"run": run_id, "event": "audit"})
        threading.Thread(target=self._follow, args=(job, proc, parent), daemon=True,
                         name=f"simguard-audit-{job.id}").start()
        return job

    def _follow(self, job: AuditJob, proc: Any, conn: Connection) -> None:
        try:
            while True:
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    break
                if msg["type"] == "progress":
                    job.frames_done, job.frames_total = msg["done"], msg["total"]
                elif msg["type"] == "done":
                    job.report = msg["report"]
                    job.frames_done = job.frames_total = int(msg["report"]["frames_stored"])
                elif msg["type"] == "error":
                    job.error = msg["error"]
            proc.join()
            if job.report is not None:
                _follow_rollback(self.daemon.registry, job.run_id, job.report)
            if job.report is None and job.error is None:
                job.error = {"kind": "AuditFailed", "status": 500, "field": None,
                             "value": proc.exitcode,
                             "message": f"the audit process exited with code {proc.exitcode}"}
        finally:
            conn.close()
            job.finished = time.time()
            job.state = "done" if job.report is not None else "failed"
            with self.daemon.lock:
                self.daemon.busy.discard(job.run_id)
            log.info("audit job %d %s", job.id, job.state,
                     extra={"run": job.run_id, "event": "audit"})

    def get(self, run_id: str, job_id: int) -> AuditJob:
        self.daemon.registry.get(run_id)  # an unknown run: 404 naming it
        job = self.jobs.get(job_id)
        if job is None or job.run_id != run_id:
            raise JobNotFound(run_id, job_id)
        return job
