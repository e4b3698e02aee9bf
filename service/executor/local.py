"""The local executor (the default): one spawned worker process per run on this machine,
talking over a multiprocessing pipe. Workers die with the daemon (PR_SET_PDEATHSIG), so a
killed daemon leaves no run locked."""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Sequence
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

from service.daemon.worker import Worker, WorkerOptions, serve_run
from service.executor.base import Executor, WorkerGone, WorkerLink
from service.logs import configure_logging
from service.torch_threads import thread_budget, usable_cpus

PR_SET_PDEATHSIG = 1


class ProcessLink(WorkerLink):
    def __init__(self, run_id: str, process: BaseProcess, conn: Connection) -> None:
        self.run_id, self.process, self.conn = run_id, process, conn

    def send(self, msg: dict[str, Any]) -> None:
        try:
            self.conn.send(msg)
        except (BrokenPipeError, OSError) as exc:
            raise WorkerGone(f"the worker of run {self.run_id} is gone") from exc

    def receive(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        try:
            while self.conn.poll():
                out.append(self.conn.recv())
        except (EOFError, OSError):
            pass  # the worker is gone; its sentinel tells the rest
        return out

    def exited(self) -> bool:
        if self.process.is_alive():
            return False
        self.process.join(1.0)
        return not self.process.is_alive()

    def exit_reason(self) -> str:
        return exit_reason(self.process.exitcode)

    def describe(self) -> str:
        code = self.process.exitcode
        return f"worker pid {self.process.pid}" + ("" if code is None else f" (exit code {code})")

    def kill(self) -> None:
        self.process.kill()

    def join(self, timeout: float) -> bool:
        self.process.join(timeout)
        return not self.process.is_alive()

    def close(self) -> None:
        self.conn.close()


class LocalExecutor(Executor):
    name = "local"

    def __init__(self) -> None:
        self.ctx = mp.get_context("spawn")

    def thread_budget(self, training: int) -> int:
        """An equal share of this machine's cores (every worker runs here)."""
        return thread_budget(usable_cpus(), training)

    def start(self, opts: WorkerOptions, memory_bytes: int) -> ProcessLink:
        parent, child = self.ctx.Pipe(duplex=True)
        proc = self.ctx.Process(target=worker_main, args=(opts, child),
                                name=f"simguard-run-{opts.run_id}")
        proc.start()
        child.close()
        return ProcessLink(opts.run_id, proc, parent)

    def wait(self, links: Sequence[WorkerLink], timeout: float) -> None:
        waitables: list[Any] = []
        for link in links:
            assert isinstance(link, ProcessLink)
            waitables += [link.conn, link.process.sentinel]
        wait(waitables, timeout=timeout)

    def close(self) -> None:
        pass  # nothing held beyond the workers, which have exited


def exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        return f"worker process killed by {signal.Signals(-code).name}"
    return f"worker process exited with code {code} without a report"


def _die_with_parent(parent_pid: int) -> None:
    """If the daemon dies (even by SIGKILL), so does this worker, releasing the run's lock."""
    # not Linux (no libc.so.6): the parent-pid check in the loop still ends orphans
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(1)


def worker_main(opts: WorkerOptions, conn: Connection) -> None:
    """The spawned process's entry point."""
    _die_with_parent(opts.parent_pid)
    configure_logging(opts.log_level, opts.log_format, run_id=opts.run_id)
    # Ctrl-C reaches the whole process group; the daemon decides how its workers stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def on_sigterm(worker: Worker) -> None:
        signal.signal(signal.SIGTERM, lambda *_: setattr(worker, "stop_reason", "interrupted"))

    try:
        code = serve_run(opts, conn, lambda: os.getppid() != opts.parent_pid, on_sigterm)
    finally:
        conn.close()
    # Everything is committed and released (or reported): skip the interpreter's teardown of
    # torch and MuJoCo, which takes seconds on a busy machine and holds up the daemon's stop.
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
