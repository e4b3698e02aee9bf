"""Shared helpers of the API tests: small real runs, a polling wait, a daemon under uvicorn."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[2]


def tiny_run(**overrides: Any) -> dict[str, Any]:
    """A MuJoCo run that checkpoints every 100 frames and learns from frame 100."""
    body: dict[str, Any] = dict(
        env_id="InvertedPendulum-v5", seed=1, hidden_sizes=[16], batch_size=16,
        replay_capacity=1000, block_size=100, learning_starts=100, train_every=4,
        target_update_every=100, epsilon_decay_frames=2000)
    body.update(overrides)
    return body


def proc_stat(pid: int) -> list[str] | None:
    """/proc/PID/stat's fields after the command's name (state, parent pid, ...); None when
    there is no such process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2:].split()


def process_gone(pid: int) -> bool:
    """Exited: no such process, or a zombie (dead, waiting for its parent or whoever adopted
    it to reap it)."""
    fields = proc_stat(pid)
    return fields is None or fields[0] == "Z"


def wait_for(check: Callable[[], Any], timeout: float = 60.0, every: float = 0.2) -> Any:
    """Poll until check() returns something truthy; fail with the last value otherwise."""
    deadline = time.monotonic() + timeout
    last: Any = None
    while time.monotonic() < deadline:
        last = check()
        if last:
            return last
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s; last value: {last!r}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_daemon(data_dir: Path, port: int, *extra: str, env: dict[str, str] | None = None,
                 argv: list[str] | None = None) -> subprocess.Popen[bytes]:
    """`python -m service.serve_cli serve` on loopback (or `argv`), ready when /readyz is."""
    cmd = argv or [sys.executable, "-m", "service.serve_cli", "serve", "--host", "127.0.0.1",
                   "--port", str(port), "--data-dir", str(data_dir), "--no-default-run", *extra]
    proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)

    def ready() -> bool:
        if proc.poll() is not None:
            out = proc.stdout.read().decode() if proc.stdout else ""
            raise AssertionError(f"daemon exited with {proc.returncode}:\n{out}")
        try:
            return httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(ready, timeout=60)
    return proc
