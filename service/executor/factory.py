"""The executor the settings name, connected (ray is imported only when it is the one)."""

from __future__ import annotations

import os
import socket

from service.errors import InvalidValue
from service.executor.base import Executor
from service.settings import Settings

PROBE_S = 5.0  # how long a start waits for the Ray head's port to answer


def open_executor(settings: Settings) -> Executor:
    """The local executor, or a connection to the Ray cluster at `settings.ray_address`
    (InvalidValue naming the field when ray is not installed or the cluster not reachable)."""
    if settings.executor == "local":
        from service.executor.local import LocalExecutor

        return LocalExecutor()
    address = settings.ray_address
    assert address is not None  # the settings refuse ray without an address
    probe_ray_address(address)
    # Ray folds similar lines of different actors into one ("[repeated 3x across cluster]"):
    # every worker line names its own run, so the daemon prints each (read when ray loads)
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    try:
        from service.executor.ray import RayExecutor
    except ModuleNotFoundError as exc:
        if exc.name != "ray":
            raise
        raise InvalidValue("executor", "ray", "ray is not installed: pip install "
                           "'simguard[cluster]' (or 'ray>=2.40')") from exc
    return RayExecutor.connect(address, settings.store, settings.ray_num_cpus)


def probe_ray_address(address: str) -> None:
    """Refuse a HOST:PORT where nothing listens (ray.init would wait there for minutes)."""
    if address == "auto":
        return  # the cluster `ray start` left on this machine; Ray says at once if none
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or "/" in address:
        raise InvalidValue("ray_address", address, "not HOST:PORT (the head's GCS port) "
                           "or 'auto'")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_S).close()
    except OSError as exc:
        raise InvalidValue("ray_address", address,
                           f"no Ray cluster answers there: {exc}") from exc
