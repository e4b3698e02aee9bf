"""Running `simguard` as a user does: a fresh process, its output and exit status."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "mujoco", "gymnasium")
SMALL = ["--replay-capacity", "400", "--block-size", "100", "--hidden-sizes", "16",
         "--learning-starts", "50", "--batch-size", "16"]


def simguard(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """`python -m service.cli ARGS` (what the `simguard` script runs)."""
    return subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, check=False)


def heavy_imports(*args: str) -> tuple[subprocess.CompletedProcess[str], set[str]]:
    """Run the command under `-X importtime`: (the result, which of HEAVY it imported)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "service.cli", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines()
             if line.startswith("import time:")}
    return proc, {m for m in HEAVY if m in names}


def messages(proc: subprocess.CompletedProcess[str]) -> list[str]:
    """stderr without `-X importtime`'s lines."""
    return [line for line in proc.stderr.splitlines() if not line.startswith("import time:")]


def wait_for(check: Callable[[], object], timeout: float = 60.0) -> None:
    """Poll check() until it is truthy; fail after timeout seconds."""
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"not true within {timeout} s: {check}")
        time.sleep(0.1)
