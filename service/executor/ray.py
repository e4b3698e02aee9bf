"""The Ray executor: each run a detached, named Ray actor (ray_actor.RunActor) that reserves
its CPUs and the memory the budget check estimated, on whichever node of the cluster has them.
Commands are actor calls; the daemon long-polls each actor for the worker's messages. Actors
outlive the daemon: a restarted daemon finds them again by name. An actor that dies (its
process killed, its node gone) fails only its run, with Ray's reason. Needs the `cluster`
extra (ray); nothing else in the service imports this module."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import signal
import threading
import time
from collections.abc import Sequence
from typing import Any

import ray
from ray.exceptions import ActorUnavailableError, RayActorError, RayError

from service.daemon.worker import WorkerOptions
from service.errors import InvalidValue
from service.executor.base import Executor, WorkerGone, WorkerLink
from service.executor.ray_actor import RunActor
from service.storage.location import StoreLocation
from service.torch_threads import thread_budget

ACTOR_PREFIX = "simguard-run-"
DRAIN_S = 1.0  # how long one poll of an actor waits for its worker's messages
# an actor Ray cannot reach for now (its node stopped answering) is asked again this often
# until Ray declares it dead (its node missed its health checks) or it answers
UNAVAILABLE_RETRY_S = 1.0
# how long a command waits for the one before it to be queued (an unreachable actor: its run
# is reported failed once Ray declares it dead)
COMMAND_TIMEOUT_S = 5.0
# the drain, the command and one spare: the worker itself trains on a thread of its own
ACTOR_CONCURRENCY = 3


def namespace_for(store: StoreLocation) -> str:
    """The Ray namespace of one store's runs: daemons of different stores on one cluster never
    see each other's actors."""
    key = store.describe() if store.clustered else str(store.data_dir.absolute())
    return "simguard-" + hashlib.sha256(key.encode()).hexdigest()[:12]


def actor_death(exc: RayError) -> str:
    """Ray's reason, in one line (its message runs to a dozen)."""
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()]
    why = next((x for x in lines if x.startswith(("The actor is dead because",
                                                  "The actor died because"))),
               lines[0] if lines else type(exc).__name__)
    ip = next((x.split(":", 1)[1].strip() for x in lines if x.startswith("ip:")), None)
    return f"run actor died{f' on node {ip}' if ip else ''}: {why[:400]}"


class ActorLink(WorkerLink):
    def __init__(self, run_id: str, actor: Any) -> None:
        self.run_id, self.actor = run_id, actor
        self.pending: Any = actor.drain.remote(DRAIN_S)
        self.retry_at: float | None = None  # when to poll an unavailable actor again
        self.last_command: Any = None
        self.finished = False  # the worker's exit message came
        self.death: str | None = None  # the actor died: why

    def send(self, msg: dict[str, Any]) -> None:
        if self.finished or self.death is not None:
            raise WorkerGone(f"the worker of run {self.run_id} is gone")
        try:
            # a threaded actor runs calls in any order: one command at a time keeps them in
            # the order sent (each returns once queued, so the wait is one round trip)
            if self.last_command is not None:
                ray.get(self.last_command, timeout=COMMAND_TIMEOUT_S)
            self.last_command = self.actor.command.remote(msg)
        except RayError as exc:
            raise WorkerGone(f"the worker of run {self.run_id} is gone: {exc}") from exc

    def receive(self) -> list[dict[str, Any]]:
        if self.pending is None:
            if self.retry_at is None or time.monotonic() < self.retry_at:
                return []
            self.pending, self.retry_at = self.actor.drain.remote(DRAIN_S), None
        ready, _ = ray.wait([self.pending], timeout=0)
        if not ready:
            return []
        try:
            msgs, done = ray.get(self.pending)
        except ActorUnavailableError:
            self.pending, self.retry_at = None, time.monotonic() + UNAVAILABLE_RETRY_S
            return []
        except RayActorError as exc:
            self.pending, self.death = None, actor_death(exc)
            return []
        self.pending = None if done else self.actor.drain.remote(DRAIN_S)
        self.finished = done
        return list(msgs)

    def exited(self) -> bool:
        return self.finished or self.death is not None

    def exit_reason(self) -> str:
        return self.death or "run actor ended without a report"

    def describe(self) -> str:
        return f"ray actor {ACTOR_PREFIX}{self.run_id}"

    def kill(self) -> None:
        with contextlib.suppress(RayError, ValueError):
            ray.kill(self.actor, no_restart=True)

    def join(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not self.exited() and time.monotonic() < deadline:
            if self.pending is not None:
                ray.wait([self.pending], timeout=max(0.0, deadline - time.monotonic()))
            else:
                time.sleep(0.1)
            self.receive()
        return self.exited()

    def close(self) -> None:
        self.kill()  # detached: it lives until killed, holding its CPUs and its name


class RayExecutor(Executor):
    name = "ray"
    outlives_daemon = True

    def __init__(self, address: str, namespace: str, num_cpus: float) -> None:
        self.address, self.namespace, self.num_cpus = address, namespace, num_cpus
        self.actor_class: Any = ray.remote(RunActor)

    def thread_budget(self, training: int) -> int:
        """The CPUs each actor reserves (`ray_num_cpus`), whatever else trains."""
        return thread_budget(self.num_cpus, 1)

    @classmethod
    def connect(cls, address: str, store: StoreLocation, num_cpus: float) -> RayExecutor:
        namespace = namespace_for(store)
        # ray.init makes SIGTERM exit the process at once; the daemon's own handler (every run
        # checkpoints first) must stay
        main = threading.current_thread() is threading.main_thread()
        on_sigterm = signal.getsignal(signal.SIGTERM) if main else None
        try:
            # the workers' lines reach the daemon's stderr, prefixed with their actor
            ray.init(address=address, namespace=namespace, log_to_driver=True,
                     configure_logging=False)
        except Exception as exc:  # whatever Ray raises for an address it cannot reach
            raise InvalidValue("ray_address", address,
                               f"cannot connect to a Ray cluster there: {exc}") from exc
        finally:
            if main:
                signal.signal(signal.SIGTERM, on_sigterm)
        return cls(address, namespace, num_cpus)

    def start(self, opts: WorkerOptions, memory_bytes: int) -> ActorLink:
        opts = dataclasses.replace(opts, parent_pid=0)  # not a child of ours
        options: dict[str, Any] = dict(
            name=ACTOR_PREFIX + opts.run_id, lifetime="detached", num_cpus=self.num_cpus,
            max_restarts=0, max_concurrency=ACTOR_CONCURRENCY)
        if memory_bytes > 0:
            options["memory"] = memory_bytes
        try:
            actor = self.actor_class.options(**options).remote(opts)
        except ValueError:  # the name is held by an actor a previous daemon left: end it
            self._kill_named(ACTOR_PREFIX + opts.run_id)
            actor = self.actor_class.options(**options).remote(opts)
        return ActorLink(opts.run_id, actor)

    def wait(self, links: Sequence[WorkerLink], timeout: float) -> None:
        refs = []
        for link in links:
            assert isinstance(link, ActorLink)
            if link.exited():
                return  # the daemon finishes it now
            if link.pending is not None:
                refs.append(link.pending)
        if refs:
            ray.wait(refs, num_returns=1, timeout=timeout)
        else:  # every actor is unavailable for now
            time.sleep(timeout)

    def attach(self, run_id: str) -> ActorLink | None:
        try:
            actor = ray.get_actor(ACTOR_PREFIX + run_id, namespace=self.namespace)
        except ValueError:
            return None
        return ActorLink(run_id, actor)

    def sweep(self, keep: set[str]) -> list[str]:
        ended = []
        for name in ray.util.list_named_actors(all_namespaces=False):
            if name.startswith(ACTOR_PREFIX) and name[len(ACTOR_PREFIX):] not in keep:
                self._kill_named(name)
                ended.append(name[len(ACTOR_PREFIX):])
        return ended

    def _kill_named(self, name: str) -> None:
        with contextlib.suppress(ValueError, RayError):
            ray.kill(ray.get_actor(name, namespace=self.namespace), no_restart=True)
        # the name is released once the GCS has marked the actor dead
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            try:
                ray.get_actor(name, namespace=self.namespace)
            except ValueError:
                return
            time.sleep(0.1)

    def close(self) -> None:
        ray.shutdown()
