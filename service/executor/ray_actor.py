"""A run's worker inside a Ray actor (service/executor/ray.py starts it): the same Worker as a
local process (service/daemon/worker.py), trained on a thread of the actor while the actor's
methods carry the daemon's commands in and the worker's messages out. Imported in the actor's
process; ray only there."""

from __future__ import annotations

import dataclasses
import threading
from collections import deque
from typing import Any

from service.daemon.worker import WorkerOptions, serve_run
from service.logs import configure_logging

MAX_HELD_SAMPLES = 20_000  # curve samples kept for a daemon that is away (hours of reports)


def _is_report(msg: Any) -> bool:
    return isinstance(msg, dict) and msg.get("type") == "status"


class QueueChannel:
    """The worker's Channel: commands in, messages out, each a queue under one condition."""

    def __init__(self) -> None:
        self.inbox: deque[Any] = deque()
        self.outbox: deque[Any] = deque()
        self.cond = threading.Condition()
        self.done = False  # the worker sent its exit and will send nothing more

    # the worker's side
    def send(self, obj: Any) -> None:
        with self.cond:
            last = self.outbox[-1] if self.outbox else None
            if _is_report(obj) and _is_report(last):
                # nobody drains (the daemon is restarting): reports fold into one, the newest
                # status with every curve sample, so the backlog stays one message
                assert last is not None
                samples = (last["samples"] + obj["samples"])[-MAX_HELD_SAMPLES:]
                self.outbox[-1] = {**obj, "samples": samples}
            else:
                self.outbox.append(obj)
            self.cond.notify_all()

    def poll(self, timeout: float | None = 0.0) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: bool(self.inbox), timeout)

    def recv(self) -> Any:
        with self.cond:
            return self.inbox.popleft()

    # the actor's methods' side
    def deliver(self, msg: Any) -> None:
        with self.cond:
            self.inbox.append(msg)
            self.cond.notify_all()

    def finish(self) -> None:
        with self.cond:
            self.done = True
            self.cond.notify_all()

    def take(self, timeout: float) -> tuple[list[Any], bool]:
        """What the worker sent (waiting up to `timeout` for something), and whether that
        was its last."""
        with self.cond:
            self.cond.wait_for(lambda: bool(self.outbox) or self.done, timeout)
            out = list(self.outbox)
            self.outbox.clear()
            return out, self.done


class RunActor:
    """Wrapped by ray.remote in the daemon; one per training run, named after it."""

    def __init__(self, opts: WorkerOptions) -> None:
        import ray

        ctx = ray.get_runtime_context()
        self.opts = dataclasses.replace(opts, placement={
            "node": ctx.get_node_id(), "node_ip": ray.util.get_node_ip_address()})
        configure_logging(opts.log_level, opts.log_format, run_id=opts.run_id)
        self.channel = QueueChannel()
        self.thread = threading.Thread(target=self._main, name=f"simguard-run-{opts.run_id}",
                                       daemon=True)
        self.thread.start()

    def _main(self) -> None:
        try:
            serve_run(self.opts, self.channel)
        finally:
            self.channel.finish()

    def command(self, msg: dict[str, Any]) -> None:
        self.channel.deliver(msg)

    def drain(self, timeout: float) -> tuple[list[Any], bool]:
        return self.channel.take(timeout)
