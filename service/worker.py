"""A run's worker process (spawned): opens the run, trains it, answers the daemon's commands
over a pipe and reports its status and curve samples. One process per run, so a crash or a
SIGKILL takes down only this run."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import time
from collections import deque
from dataclasses import asdict, dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from service.errors import Conflict
from service.worker_errors import describe

if TYPE_CHECKING:
    from service.views import Progress

PR_SET_PDEATHSIG = 1
OPEN_RETRY_S = 15.0  # a killed predecessor may hold the run's lock for a moment


@dataclass(frozen=True)
class WorkerOptions:
    data_dir: str
    run_id: str
    total_frames: int | None
    torch_threads: int
    status_interval_s: float
    parent_pid: int


def _die_with_parent(parent_pid: int) -> None:
    """If the daemon dies (even by SIGKILL), so does this worker, releasing the run's lock."""
    # not Linux (no libc.so.6): the parent-pid check in the loop still ends orphans
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(1)


class Worker:
    def __init__(self, opts: WorkerOptions, conn: Connection) -> None:
        self.opts, self.conn = opts, conn
        self.run: Any = None
        self.paused = False
        self.stop_reason: str | None = None  # "stopped" (by a command) or "interrupted"
        self.returns: deque[float] = deque(maxlen=20)
        self.interval_returns: list[float] = []
        self.samples: list[dict[str, Any]] = []
        self.fps = 0.0
        self.collected = 0
        self.resumed_from = 0

    def open(self) -> None:
        from service.run import Run

        deadline = time.monotonic() + OPEN_RETRY_S
        while True:
            try:
                self.run = Run.open(Path(self.opts.data_dir), self.opts.run_id,
                                    torch_threads=self.opts.torch_threads)
                break
            except Conflict:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.resumed_from = self.run.frame

    def status(self, now: Progress) -> dict[str, Any]:
        return {
            "frame": now.frame, "episodes": now.episodes, "updates": now.updates,
            "last_return": now.last_return,
            "mean_return": sum(self.returns) / len(self.returns) if self.returns else None,
            "loss": now.loss, "epsilon": now.epsilon, "fps": self.fps,
            "replay_window": list(now.replay_window) if now.replay_window else None,
            "replay_size": now.replay_size, "replay_capacity": now.replay_capacity,
            "resumed_from": self.resumed_from, "paused": self.paused, "pid": os.getpid()}

    def send_status(self) -> None:
        now = self.run.progress()
        self.samples.append({
            "frame": now.frame, "episode": max(now.episodes - 1, 0),
            "episode_return": (sum(self.interval_returns) / len(self.interval_returns)
                               if self.interval_returns else None),
            "loss": now.loss, "epsilon": now.epsilon, "fps": self.fps, "t": time.time()})
        self.interval_returns = []
        self.conn.send({"type": "status", "status": self.status(now), "samples": self.samples})
        self.samples = []

    def handle(self, msg: dict[str, Any]) -> None:
        op = msg.get("op")
        try:
            result: Any = None
            if op == "pause":
                self.paused = True
            elif op == "resume":
                self.paused = False
            elif op in ("stop", "shutdown"):
                self.stop_reason = "stopped" if op == "stop" else "interrupted"
            elif op == "restore":
                result = asdict(self.run.restore(int(msg["frame"]), mode=msg.get("mode")))
                self.after_restore()
            else:
                raise ValueError(f"op={op!r}: unknown worker command")
            reply = {"type": "reply", "id": msg.get("id"), "ok": True, "result": result}
        except Exception as exc:  # the error travels to the API caller as a RemoteError
            reply = {"type": "reply", "id": msg.get("id"), "ok": False, "error": describe(exc)}
        self.conn.send(reply)
        self.send_status()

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
            if os.getppid() != opts.parent_pid:
                return "interrupted"
            if not self.paused:
                if opts.total_frames is not None and run.frame >= opts.total_frames:
                    return "finished"
                self.step_some(32)
            now = time.monotonic()
            if now - last_status >= opts.status_interval_s:
                # frames collected, not frame difference: a rollback moves the frame back
                self.fps = 0.0 if self.paused else self.collected / (now - t_fps)
                t_fps, self.collected, last_status = now, 0, now
                self.send_status()

    def step_some(self, n: int) -> None:
        run = self.run
        total = self.opts.total_frames
        for _ in range(n if total is None else min(n, total - run.frame)):
            restores = run.session_restores
            run.step(1)
            self.collected += 1
            if run.session_restores != restores:
                self.after_restore()
            elif run.episode_ended and run.last_return is not None:
                # needs_reset right after a step means this step ended the episode
                self.returns.append(run.last_return)
                self.interval_returns.append(run.last_return)


def worker_main(opts: WorkerOptions, conn: Connection) -> None:
    _die_with_parent(opts.parent_pid)
    # Ctrl-C reaches the whole process group; the daemon decides how its workers stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    worker = Worker(opts, conn)
    signal.signal(signal.SIGTERM, lambda *_: setattr(worker, "stop_reason", "interrupted"))
    try:
        worker.open()
        worker.send_status()
        state = worker.train()
        worker.send_status()
        worker.run.close()
        conn.send({"type": "exit", "state": state, "frame": worker.run.frame})
    except Exception as exc:  # reported to the daemon, which marks the run failed
        conn.send({"type": "exit", "state": "failed", "error": describe(exc)})
        raise
    finally:
        conn.close()
