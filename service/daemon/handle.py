"""The daemon's side of one worker: its link (service/executor), pending requests and last
report."""

from __future__ import annotations

import threading
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from service.executor.base import WorkerLink


@dataclass
class Handle:
    """The daemon's side of one worker."""

    run_id: str
    link: WorkerLink
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    futures: dict[int, Future[Any]] = field(default_factory=dict)
    next_id: int = 0
    status: dict[str, Any] = field(default_factory=dict)
    exited: dict[str, Any] | None = None
    exit_waiters: list[Future[Any]] = field(default_factory=list)
