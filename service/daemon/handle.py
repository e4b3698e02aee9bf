"""The daemon's side of one worker process: its pipe, pending requests and last report."""

from __future__ import annotations

import signal
import threading
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any


@dataclass
class Handle:
    """The daemon's side of one worker process."""

    run_id: str
    process: BaseProcess
    conn: Connection
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    futures: dict[int, Future[Any]] = field(default_factory=dict)
    next_id: int = 0
    status: dict[str, Any] = field(default_factory=dict)
    exited: dict[str, Any] | None = None
    exit_waiters: list[Future[Any]] = field(default_factory=list)


def exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        return f"worker process killed by {signal.Signals(-code).name}"
    return f"worker process exited with code {code} without a report"
