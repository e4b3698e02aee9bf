"""The training daemon: one worker per run, at most max_concurrent_runs at a time (and within
the memory budget), the others pending. Its executor (service/executor) says where workers
run: spawned processes here, or Ray actors. A supervisor thread owns the workers: it starts
them, reads their reports, and marks a run failed when its worker dies."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import threading
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from service.audit.jobs import AuditJobs
from service.config import RunConfig
from service.daemon.budget import check_budget
from service.daemon.handle import Handle
from service.daemon.offline import delete_offline, restore_offline
from service.daemon.registry import ACTIVE, Registry, RunRecord
from service.daemon.worker import WorkerOptions
from service.errors import Conflict, RemoteError, TooMany, WrongState
from service.executor.base import Executor, WorkerGone
from service.presets import preset_config
from service.settings import Settings

log = logging.getLogger("simguard.daemon")


class Daemon:
    def __init__(self, settings: Settings, executor: Executor | None = None) -> None:
        """`executor`: where workers run (default: local processes, or the one the settings
        name, connected here)."""
        from service.executor.factory import open_executor

        self.settings = settings
        self.data_dir = Path(settings.data_dir)
        self.store = settings.store
        try:
            self.registry = Registry(self.store)
        except BaseException:
            if executor is not None:  # the daemon owns it from here on
                executor.close()
            raise
        try:
            self.executor = executor if executor is not None else open_executor(settings)
        except BaseException:
            self.registry.close()
            raise
        self.workers: dict[str, Handle] = {}
        self.shared_budget: int | None = None  # the threads each worker was last told it may use
        self.busy: set[str] = set()  # runs opened outside a worker (an offline restore)
        self.audits = AuditJobs(self)  # held in `busy` while they run
        self.lock = threading.RLock()
        self.stopping = threading.Event()
        self.ctx = mp.get_context("spawn")  # for audit jobs, which always run here
        self._thread = threading.Thread(target=self._supervise, name="simguard-supervisor",
                                        daemon=True)

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> None:
        """Recover what the last daemon left (runs that were training resume, or stop when
        resume_on_start is off), then start supervising."""
        from service.storage.delete import sweep_deleted

        for run_id in sweep_deleted(self.store):
            log.info("removed the files of run %s, whose delete was interrupted", run_id,
                     extra={"run": run_id, "event": "delete"})
        for run_id in self.registry.tombstoned():
            try:
                freed = delete_offline(self.store, self.registry, run_id)
            except Conflict as exc:  # open in another process: it stays hidden, next start
                log.warning("marked deleted by an older version, kept: %s", exc,
                            extra={"run": run_id, "event": "delete"})
                continue
            log.info("marked deleted by an older version: %d bytes freed", freed,
                     extra={"run": run_id, "event": "delete"})
        self._reattach()
        for rec in self.registry.all():
            if rec.state in ("running", "pending") and rec.id not in self.workers:
                self.registry.set_state(rec.id, "pending" if self.settings.resume_on_start
                                        else "stopped")
        self._thread.start()

    def _reattach(self) -> None:
        """Workers that outlive a daemon (Ray actors) are found again by their runs; workers
        of runs this daemon does not hold any more are ended."""
        if not self.executor.outlives_daemon:
            return
        active = {rec.id: rec.state for rec in self.registry.all() if rec.state in ACTIVE}
        for run_id in self.executor.sweep(set(active)):
            log.warning("ended a worker left running for a run that is not active",
                        extra={"run": run_id, "event": "killed"})
        for run_id, state in sorted(active.items()):
            link = self.executor.attach(run_id)
            if link is None:
                continue
            h = Handle(run_id, link)
            self.workers[run_id] = h
            if state == "pending":  # started just before the last daemon died
                self.registry.set_state(run_id, "running")
            # the reply carries the worker's status (paused or not), recorded before start
            # returns; a worker too busy to answer at once is reported as it reports
            self._send(h, {"op": "status"})
            log.info("reattached to %s", link.describe(),
                     extra={"run": run_id, "event": "reattach"})

    def supervising(self) -> bool:
        return self._thread.is_alive() and not self.stopping.is_set()

    def shutdown(self) -> None:
        """Every worker checkpoints and exits; their runs keep their state for the next start."""
        self.stopping.set()
        with self.lock:
            handles = list(self.workers.items())
        log.info("stopping: %d runs checkpoint", len(handles),
                 extra={"event": "shutdown", "runs": len(handles)})
        for _, h in handles:
            self._send(h, {"op": "shutdown"})
        timeout = self.settings.stop_timeout_s
        if self._thread.is_alive():
            # Only the supervising thread waits on workers: a second waiter on the same child
            # gets ECHILD, which multiprocessing reads as "still running".
            self._thread.join(timeout)
            with self.lock:
                stuck = list(self.workers.items())
            for run_id, h in stuck:
                log.error("did not stop within %.0f s: killed", timeout,
                          extra={"run": run_id, "event": "killed"})
                h.link.kill()
            self._thread.join(5.0)
        else:
            for run_id, h in handles:
                if not h.link.join(timeout):
                    log.error("did not stop within %.0f s: killed", timeout,
                              extra={"run": run_id, "event": "killed"})
                    h.link.kill()
                    h.link.join(timeout)
        self.executor.close()
        self.registry.close()

    # --- requests -------------------------------------------------------------------------

    def create(self, config: RunConfig, total_frames: int | None) -> str:
        """Create the run (validated, its first checkpoint stored) and queue it."""
        from service.run import Run

        if len(self.registry.all()) >= self.settings.max_runs:
            raise TooMany("max_runs", self.settings.max_runs, "the daemon holds that many runs")
        fp = check_budget(config, self.settings.memory_budget_bytes)
        run = Run.create(config, self.store, torch_threads=self.settings.fixed_torch_threads)
        run.close()
        self.registry.add(run.id, total_frames, fp.total)
        log.info("created (%s, %s frames)", config.env_id, total_frames or "unlimited",
                 extra={"run": run.id, "event": "create"})
        return run.id

    def record(self, run_id: str) -> RunRecord:
        return self.registry.get(run_id)

    def live(self, run_id: str) -> dict[str, Any] | None:
        with self.lock:
            h = self.workers.get(run_id)
            return dict(h.status) if h is not None and h.status else None

    def pause(self, run_id: str) -> Future[Any]:
        return self._transition(run_id, "pause", ("running",), "paused")

    def resume(self, run_id: str) -> Future[Any]:
        return self._transition(run_id, "resume", ("paused", "stopped", "failed", "finished"),
                                "running")

    def stop(self, run_id: str) -> Future[Any]:
        return self._transition(run_id, "stop", ACTIVE, "stopped")

    def _transition(self, run_id: str, op: str, allowed: tuple[str, ...],
                    target: str) -> Future[Any]:
        with self.lock:
            rec = self.registry.get(run_id)
            if rec.state not in allowed or run_id in self.busy:
                raise WrongState(run_id, rec.state, op)
            if op == "resume" and rec.state == "finished" and rec.total_frames is not None \
                    and rec.status.get("frame", 0) >= rec.total_frames:
                raise WrongState(run_id, rec.state, "resume: it trained all its frames")
            h = self.workers.get(run_id)
            if h is None:  # no worker: the state alone changes (resume queues the run)
                self.registry.set_state(run_id, "pending" if op == "resume" else target)
                done: Future[Any] = Future()
                done.set_result(None)
                return done
            if op == "stop":  # answered once the worker has checkpointed and exited
                waiter: Future[Any] = Future()
                h.exit_waiters.append(waiter)
                self._send(h, {"op": op})
                return waiter
            fut = self._send(h, {"op": op})
            self.registry.set_state(run_id, target)
            return fut

    def restore(self, run_id: str, frame: int, mode: str | None) -> Future[Any] | dict[str, Any]:
        """A worker's run restores itself; a run without one is opened here (a report dict)."""
        with self.lock:
            h = self.workers.get(run_id)
            if h is not None:
                return self._send(h, {"op": "restore", "frame": frame, "mode": mode})
        with self._offline(run_id, "restore (it is about to start)"):
            report = restore_offline(self.store, self.registry, run_id, frame, mode,
                                     self.settings.fixed_torch_threads)
        log.info("restored to frame %d (%s, asked for %d, no worker): %d frames discarded",
                 report["frame_after"], report["mode"], report["target_frame"],
                 report["frames_discarded"],
                 extra={"run": run_id, "event": "restore", "frame": report["frame_after"]})
        return report

    def delete(self, run_id: str) -> None:
        """Forget a run that is not active and remove its rows and files from the store."""
        with self._offline(run_id, "delete (stop it first)"):
            freed = delete_offline(self.store, self.registry, run_id)
        log.info("deleted, %d bytes freed", freed, extra={"run": run_id, "event": "delete"})

    @contextlib.contextmanager
    def _offline(self, run_id: str, what: str) -> Iterator[None]:
        """Hold a run without a worker for an operation here (the scheduler leaves it alone)."""
        with self.lock:
            rec = self.registry.get(run_id)
            if run_id in self.workers or run_id in self.busy or rec.state == "pending":
                raise WrongState(run_id, rec.state, what)
            self.busy.add(run_id)
        try:
            yield
        finally:
            with self.lock:
                self.busy.discard(run_id)

    # --- the supervisor thread ------------------------------------------------------------

    def _send(self, h: Handle, msg: dict[str, Any]) -> Future[Any]:
        fut: Future[Any] = Future()
        with h.send_lock:
            h.next_id += 1
            h.futures[h.next_id] = fut
            try:
                h.link.send({**msg, "id": h.next_id})
            except WorkerGone:
                h.futures.pop(h.next_id)
                fut.set_exception(WrongState(h.run_id, "exiting", str(msg.get("op"))))
        return fut

    def _supervise(self) -> None:
        while True:
            with self.lock:
                handles = dict(self.workers)
            if self.stopping.is_set() and not handles:
                return
            if handles:
                self.executor.wait([h.link for h in handles.values()], 0.2)
            else:
                self.stopping.wait(0.2)
            for run_id, h in handles.items():
                self._drain(run_id, h)
                if h.link.exited():
                    self._drain(run_id, h)
                    self._finish(run_id, h)
            if not self.stopping.is_set():
                self._schedule()

    def _drain(self, run_id: str, h: Handle) -> None:
        for msg in h.link.receive():
            self._on_message(run_id, h, msg)

    def _on_message(self, run_id: str, h: Handle, msg: dict[str, Any]) -> None:
        kind = msg.get("type")
        if kind == "status":
            with self.lock:
                h.status = msg["status"]
            self.registry.set_status(run_id, msg["status"])
            if msg["samples"]:
                self.registry.add_samples(run_id, msg["samples"])
        elif kind == "truncate":
            self.registry.truncate_samples(run_id, int(msg["frame"]))
        elif kind == "reply":
            if "status" in msg:  # recorded before the caller hears the answer
                self._on_message(run_id, h, {**msg, "type": "status"})
            fut = h.futures.pop(msg["id"], None)
            if fut is not None:
                if msg["ok"]:
                    fut.set_result(msg["result"])
                else:
                    fut.set_exception(RemoteError(msg["error"]))
        elif kind == "exit":
            h.exited = msg

    def _finish(self, run_id: str, h: Handle) -> None:
        with self.lock:
            self.workers.pop(run_id, None)
        ex = h.exited
        log.debug("%s exited", h.link.describe(), extra={"run": run_id, "event": "exit"})
        if ex is not None and "frame" in ex:  # where the worker's last checkpoint left it
            self.registry.set_status(run_id, {**h.status, "frame": ex["frame"]})
        if ex is None or ex["state"] == "failed":
            err = ex["error"]["message"] if ex else h.link.exit_reason()
            if ex is None:  # a worker that reported its failure has logged it
                log.error("failed: %s", err, extra={"run": run_id, "event": "failure"})
            self.registry.set_state(run_id, "failed", err)
        elif ex["state"] in ("stopped", "finished"):
            self.registry.set_state(run_id, ex["state"])
        elif not self.stopping.is_set():  # SIGTERM to the worker alone: it stopped cleanly
            self.registry.set_state(run_id, "stopped", "worker received SIGTERM")
        for fut in h.futures.values():
            if not fut.done():
                fut.set_exception(WrongState(run_id, "exited", "finish the request"))
        for waiter in h.exit_waiters:
            waiter.set_result(None)
        h.link.close()
        if not self.stopping.is_set():
            self._share_threads()

    def _schedule(self) -> None:
        with self.lock:
            if len(self.workers) >= self.settings.max_concurrent_runs:
                return
            records = self.registry.all()
            used = sum(r.memory_bytes for r in records if r.id in self.workers)
            for rec in records:
                if len(self.workers) >= self.settings.max_concurrent_runs:
                    break
                if rec.state != "pending" or rec.id in self.busy:
                    continue
                if used + rec.memory_bytes > self.settings.memory_budget_bytes:
                    break  # first come, first served: a big run is not overtaken
                used += rec.memory_bytes
                self._spawn(rec)

    def _spawn(self, rec: RunRecord) -> None:
        s = self.settings
        budget = self.executor.thread_budget(len(self.workers) + 1)
        # absolute: a worker elsewhere (a Ray actor) does not start in this directory
        opts = WorkerOptions(str(self.data_dir.absolute()), rec.id, rec.total_frames,
                             s.torch_threads, s.status_interval_s, os.getpid(), s.log_level,
                             s.log_format, s.log_summary_interval_s, s.database,
                             thread_budget=budget)
        link = self.executor.start(opts, rec.memory_bytes)
        self.workers[rec.id] = Handle(rec.id, link)  # live status: from its first report
        self.registry.set_state(rec.id, "running")
        log.info("%s", link.describe(), extra={"run": rec.id, "event": "spawn"})
        self._share_threads()

    def _share_threads(self) -> None:
        """With an automatic torch_threads, each worker hears its share of the cores when the
        runs training change (a lone SAC or TD3 run gets two threads, two runs one each)."""
        if self.settings.torch_threads is not None:
            return
        with self.lock:
            budget = self.executor.thread_budget(len(self.workers))
            if budget == self.shared_budget:
                return
            self.shared_budget = budget
            handles = list(self.workers.values())  # a new one has it already: a no-op there
        for h in handles:
            self._send(h, {"op": "threads", "budget": budget}).add_done_callback(
                lambda fut, run_id=h.run_id: _log_failed_share(run_id, fut))


def _log_failed_share(run_id: str, fut: Future[Any]) -> None:
    exc = fut.exception()
    if exc is not None and not isinstance(exc, WrongState):  # WrongState: it is exiting
        log.warning("could not change its torch threads: %s", exc,
                    extra={"run": run_id, "event": "threads"})


def default_config(env_id: str, frames: int | None = None) -> RunConfig:
    """The daemon's demonstration run (see service.presets)."""
    return preset_config(env_id, frames=frames or 60_000)
