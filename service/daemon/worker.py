"""A run's worker: opens the run, trains it, answers the daemon's commands over a channel
and reports its status and curve samples. Where it runs is the executor's business
(service/executor/): a spawned process per run over a pipe (local.py), or a Ray actor
(ray_actor.py); either way a crash takes down only this run."""

from __future__ import annotations

import logging
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from service.daemon.summary import ViolationSummary
from service.errors import Conflict, describe
from service.logs import LogFormat
from service.storage.location import StoreLocation
from service.torch_threads import AutoThreads

if TYPE_CHECKING:
    from service.history import Progress

OPEN_RETRY_S = 15.0  # a killed predecessor may hold the run's lock for a moment
STOP_REASONS = {"stopped": "stop command", "interrupted": "shutdown"}
log = logging.getLogger("simguard.worker")


class Channel(Protocol):
    """The worker's end of its link to the daemon (a multiprocessing Connection is one)."""

    def send(self, obj: Any) -> None: ...

    def poll(self, timeout: float | None = 0.0) -> bool: ...

    def recv(self) -> Any: ...


@dataclass(frozen=True)
class WorkerOptions:
    data_dir: str
    run_id: str
    total_frames: int | None
    torch_threads: int | None  # None: automatic, within thread_budget (service/torch_threads)
    status_interval_s: float
    parent_pid: int  # the daemon's pid (local workers die with it); 0: none to watch
    log_level: str = "info"
    log_format: LogFormat = "text"
    log_summary_interval_s: float = 10.0
    database: str | None = None  # the cluster store's URL (None: embedded in data_dir)
    thread_budget: int = 1  # the threads an automatic count may use (the daemon updates it)
    # facts the executor adds to every status report (a Ray actor's node)
    placement: dict[str, Any] = field(default_factory=dict)


class Worker:
    def __init__(self, opts: WorkerOptions, conn: Channel,
                 daemon_gone: Callable[[], bool] = lambda: False) -> None:
        self.opts, self.conn = opts, conn
        self.daemon_gone = daemon_gone
        self.run: Any = None
        self.paused = False
        self.stop_reason: str | None = None  # "stopped" (by a command) or "interrupted"
        self.returns: deque[float] = deque(maxlen=20)
        self.interval_returns: list[float] = []
        self.samples: list[dict[str, Any]] = []
        self.fps = 0.0
        self.collected = 0
        self.resumed_from = 0
        self.summary: ViolationSummary | None = None
        self.threads = AutoThreads(opts.torch_threads, opts.thread_budget)

    def open(self) -> None:
        from service.run import Run

        deadline = time.monotonic() + OPEN_RETRY_S
        while True:
            try:
                self.run = Run.open(StoreLocation(Path(self.opts.data_dir), self.opts.database),
                                    self.opts.run_id, torch_threads=self.threads.threads)
                break
            except Conflict:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.resumed_from = self.run.frame
        self.summary = ViolationSummary(self.run, self.opts.log_summary_interval_s)
        if self.run.frame == 0:
            log.info("started at frame 0 (%s)", self.run.config.env_id,
                     extra={"event": "start", "frame": 0})
        else:
            log.info("resumed at frame %d from its newest checkpoint", self.run.frame,
                     extra={"event": "resume", "frame": self.run.frame})

    def status(self, now: Progress) -> dict[str, Any]:
        return {
            "frame": now.frame, "episodes": now.episodes, "updates": now.updates,
            "last_return": now.last_return,
            "mean_return": sum(self.returns) / len(self.returns) if self.returns else None,
            "loss": now.loss, "epsilon": now.epsilon, "fps": self.fps,
            "replay_window": list(now.replay_window) if now.replay_window else None,
            "replay_size": now.replay_size, "replay_capacity": now.replay_capacity,
            "resumed_from": self.resumed_from, "paused": self.paused, "pid": os.getpid(),
            "update_impl": now.update_impl.name, "update_impl_reason": now.update_impl.reason,
            "torch_threads": self.threads.threads,
            # the worker's process CPU time so far: what a run costs wherever it runs
            "cpu_s": round(time.process_time(), 3), **self.opts.placement}

    def report(self) -> dict[str, Any]:
        """The status now and the curve samples since the last report (one more: now)."""
        now = self.run.progress()
        self.samples.append({
            "frame": now.frame, "episode": max(now.episodes - 1, 0),
            "episode_return": (sum(self.interval_returns) / len(self.interval_returns)
                               if self.interval_returns else None),
            "loss": now.loss, "epsilon": now.epsilon, "fps": self.fps, "t": time.time()})
        self.interval_returns = []
        out = {"status": self.status(now), "samples": self.samples}
        self.samples = []
        return out

    def send_status(self) -> None:
        self.conn.send({"type": "status", **self.report()})

    def handle(self, msg: dict[str, Any]) -> None:
        op = msg.get("op")
        try:
            result: Any = None
            if op == "pause":
                self.paused = True
                log.info("paused at frame %d", self.run.frame,
                         extra={"event": "pause", "frame": self.run.frame})
            elif op == "resume":
                self.paused = False
                log.info("continues at frame %d", self.run.frame,
                         extra={"event": "continue", "frame": self.run.frame})
            elif op == "status":  # the reply carries it (a daemon reattaching asks)
                pass
            elif op in ("stop", "shutdown"):
                self.stop_reason = "stopped" if op == "stop" else "interrupted"
            elif op == "threads":  # the runs training changed: the automatic count's share
                self.threads.set_budget(int(msg["budget"]))
                self.fit_threads()
            elif op == "restore":
                result = asdict(self.run.restore(int(msg["frame"]), mode=msg.get("mode")))
                self.after_restore()
                self.log_restore(result)
            else:
                raise ValueError(f"op={op!r}: unknown worker command")
            reply = {"type": "reply", "id": msg.get("id"), "ok": True, "result": result}
        except Exception as exc:  # the error travels to the API caller as a RemoteError
            reply = {"type": "reply", "id": msg.get("id"), "ok": False, "error": describe(exc)}
        # The reply carries the status after the command, and the daemon records it before it
        # answers the API caller: a read right after the answer shows the command's effect.
        self.conn.send({**reply, **self.report()})

    def fit_threads(self) -> None:
        before, impl = self.threads.threads, self.run.learner.update_impl().name
        if self.threads.fit(impl):
            log.info("torch threads %d -> %d (%s update, budget %d)", before,
                     self.threads.threads, impl, self.threads.budget,
                     extra={"event": "threads", "frame": self.run.frame,
                            "threads": self.threads.threads})

    def log_restore(self, report: dict[str, Any]) -> None:
        if self.summary is not None:
            self.summary.manual_restore()
        log.info("restored to frame %d (%s, asked for %d, from frame %d): %d frames "
                 "discarded, %.1f ms", report["frame_after"], report["mode"],
                 report["target_frame"], report["frame_before"], report["frames_discarded"],
                 report["seconds"] * 1000,
                 extra={"event": "restore", "frame": report["frame_after"],
                        "frame_before": report["frame_before"], "mode": report["mode"],
                        "restore_id": report["id"]})

    def after_restore(self) -> None:
        frame = self.run.frame
        self.samples = [s for s in self.samples if s["frame"] <= frame]
        self.conn.send({"type": "truncate", "frame": frame})

    def train(self) -> str:
        """The loop; returns the final state: stopped, finished or interrupted."""
        run, opts = self.run, self.opts
        last_status = t_fps = time.monotonic()
        self.collected = 0
        while True:
            try:
                while not self.stop_reason and self.conn.poll(0 if not self.paused else 0.2):
                    self.handle(self.conn.recv())
            except (EOFError, OSError):
                return "interrupted"  # the daemon is gone: checkpoint and end
            if self.stop_reason:
                return self.stop_reason
            if self.daemon_gone():
                return "interrupted"
            if not self.paused:
                if opts.total_frames is not None and run.frame >= opts.total_frames:
                    return "finished"
                self.step_some(32)
                self.fit_threads()
            if self.summary is not None:
                self.summary.maybe_log()
            now = time.monotonic()
            if now - last_status >= opts.status_interval_s:
                # frames collected, not frame difference: a rollback moves the frame back
                self.fps = 0.0 if self.paused else self.collected / (now - t_fps)
                t_fps, self.collected, last_status = now, 0, now
                if not self.paused:  # a paused run has nothing new: it writes nothing
                    self.send_status()

    def step_some(self, n: int) -> None:
        run = self.run
        total = self.opts.total_frames
        for _ in range(n if total is None else min(n, total - run.frame)):
            restores, violations, frame = run.session_restores, run.session_violations, run.frame
            run.step(1)
            self.collected += 1
            if run.session_violations != violations and self.summary is not None:
                self.summary.note_frame(frame)
            if run.session_restores != restores:
                self.after_restore()
            elif run.episode_ended and run.last_return is not None:
                # needs_reset right after a step means this step ended the episode
                self.returns.append(run.last_return)
                self.interval_returns.append(run.last_return)


def serve_run(opts: WorkerOptions, conn: Channel,
              daemon_gone: Callable[[], bool] = lambda: False,
              stop_on: Callable[[Worker], None] = lambda _: None) -> int:
    """Open, train and close the run, telling the daemon how it ended (the last message is
    always an `exit`); the exit status for the process. `stop_on(worker)` lets the caller
    wire a signal to the worker before it opens the run."""
    worker = Worker(opts, conn, daemon_gone)
    stop_on(worker)
    try:
        worker.open()
        worker.send_status()
        state = worker.train()
        if worker.summary is not None:
            worker.summary.maybe_log(force=True)
        worker.send_status()
        worker.run.close()
        frame = worker.run.frame
        if state == "finished":
            log.info("finished at frame %d (checkpointed)", frame,
                     extra={"event": "finish", "frame": frame})
        else:
            log.info("checkpointed at frame %d on stop (%s)", frame, STOP_REASONS[state],
                     extra={"event": "checkpoint", "frame": frame, "reason": state})
        conn.send({"type": "exit", "state": state, "frame": frame})
    except Exception as exc:  # reported to the daemon, which marks the run failed
        log.exception("failed: %s", exc, extra={"event": "failure"})
        conn.send({"type": "exit", "state": "failed", "error": describe(exc)})
        return 1
    return 0
