"""The executor interface: how the daemon starts a run's worker, sends it commands, hears its
reports and learns that it ended. The messages are the worker's protocol (service/daemon/
worker.py) whatever carries them, so the daemon does not know which executor runs."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

from service.daemon.worker import WorkerOptions
from service.errors import SimguardError


class WorkerGone(SimguardError):
    """A command could not reach a worker: it is exiting or dead (its exit tells why)."""


class WorkerLink(ABC):
    """The daemon's end of one running worker."""

    run_id: str

    @abstractmethod
    def send(self, msg: dict[str, Any]) -> None:
        """Deliver a command (WorkerGone when the worker cannot take it any more)."""

    @abstractmethod
    def receive(self) -> list[dict[str, Any]]:
        """The messages that arrived since the last call, without waiting."""

    @abstractmethod
    def exited(self) -> bool:
        """Whether the worker is gone (its messages are then all received)."""

    @abstractmethod
    def exit_reason(self) -> str:
        """Why a worker that sent no exit message is gone (a signal, a dead node)."""

    @abstractmethod
    def describe(self) -> str:
        """Where it runs, for log lines (a pid, an actor on a node)."""

    @abstractmethod
    def kill(self) -> None:
        """End it now, without a checkpoint (a worker that did not stop in time)."""

    @abstractmethod
    def join(self, timeout: float) -> bool:
        """Wait up to `timeout` for it to end; whether it did."""

    @abstractmethod
    def close(self) -> None:
        """Release what the link holds, once the worker has exited."""


class Executor(ABC):
    """Starts workers and waits on them. Only the daemon's supervisor thread waits."""

    name: str
    # whether a worker outlives the daemon that started it (a daemon that restarts then
    # reattaches to it instead of starting it again)
    outlives_daemon: bool = False

    @abstractmethod
    def start(self, opts: WorkerOptions, memory_bytes: int) -> WorkerLink:
        """Start a worker for the run `opts` names, reserving `memory_bytes` for it."""

    def thread_budget(self, training: int) -> int:
        """The torch threads an automatic count may give each worker while `training` run at
        once (service/torch_threads.py); one where the executor cannot tell."""
        return 1

    @abstractmethod
    def wait(self, links: Sequence[WorkerLink], timeout: float) -> None:
        """Block until one of `links` has a message or has ended, or `timeout` passed."""

    def attach(self, run_id: str) -> WorkerLink | None:
        """The worker a previous daemon left running for the run, if there is one."""
        return None

    def sweep(self, keep: set[str]) -> list[str]:
        """End workers a previous daemon left for runs outside `keep`; the runs they had."""
        return []

    @abstractmethod
    def close(self) -> None:
        """Disconnect (every worker has exited or was killed)."""
