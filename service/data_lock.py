"""One owner per data directory: an exclusive flock on `simguard.lock` inside it, taken before
anything in the directory is read or written and held for the owner's life (the daemon, or a
CLI command that writes). The file names its holder (pid, port, command) so that a second
owner can say who is in the way. The kernel drops the lock when the holder dies, even by
SIGKILL, so a stale file never blocks anyone."""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import functools
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from service.errors import Conflict, NotFound

LOCK_NAME = "simguard.lock"


class DataDirBusy(Conflict):
    """Another process owns the data directory."""

    def __init__(self, data_dir: Path, holder: dict[str, Any] | None) -> None:
        super().__init__(f"data_dir={str(data_dir)!r}: in use by {describe_holder(holder)}; "
                         "stop it first, or use another data directory")
        self.field, self.value = "data_dir", str(data_dir)
        self.holder = holder


class DataDirMissing(NotFound):
    def __init__(self, data_dir: Path) -> None:
        super().__init__(f"data_dir={str(data_dir)!r}: no such directory")
        self.field, self.value = "data_dir", str(data_dir)


def describe_holder(holder: dict[str, Any] | None) -> str:
    if not holder:
        return "another simguard process (it has not written its pid yet)"
    where = f", port {holder['port']}" if holder.get("port") is not None else ""
    return f"{holder.get('command', 'simguard')} (pid {holder.get('pid')}{where})"


class DataLock:
    """A held lock; `release()` (or process exit) frees it."""

    def __init__(self, data_dir: Path, fd: int) -> None:
        self.data_dir, self._fd = data_dir, fd

    @classmethod
    def acquire(cls, data_dir: Path, command: str, port: int | None = None,
                create: bool = True) -> DataLock:
        """Take the lock or raise DataDirBusy naming the holder. `create`: make the directory
        when it is missing (then it holds only the lock file); else DataDirMissing."""
        if not data_dir.is_dir():
            if not create:
                raise DataDirMissing(data_dir)
            data_dir.mkdir(parents=True, exist_ok=True)
        # O_CREAT without O_TRUNC: opening the holder's file must not change a byte of it
        fd = os.open(data_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(fd)
            os.close(fd)
            raise DataDirBusy(data_dir, holder) from None
        except BaseException:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "port": port, "command": command})
                  .encode(), 0)
        return cls(data_dir, fd)

    def release(self) -> None:
        if self._fd < 0:
            return
        fd, self._fd = self._fd, -1
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)  # nobody holds it: say so to whoever reads it
        os.close(fd)  # closing the only descriptor drops the flock

    def __enter__(self) -> DataLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def holds_data_dir(command: str, create: Callable[[argparse.Namespace], bool]) -> Callable[
        [Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    """For a CLI command that writes to `--data-dir`: it owns the directory while it runs, so
    with a daemon or another writer there it exits at once, naming the holder. `create`:
    whether the command may make the directory."""
    def wrap(cmd: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        @functools.wraps(cmd)
        def run(args: argparse.Namespace) -> int:
            with DataLock.acquire(Path(args.data_dir), command, create=create(args)):
                return cmd(args)
        return run
    return wrap


def holder_of(data_dir: Path) -> dict[str, Any] | None:
    """Who holds the directory's lock now (None when nobody does). Creates nothing."""
    try:
        fd = os.open(data_dir / LOCK_NAME, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read(fd) or {}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _read(fd: int) -> dict[str, Any] | None:
    try:
        value = json.loads(os.pread(fd, 4096, 0) or b"null")
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None
