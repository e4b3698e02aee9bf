"""The daemon's own records (service/storage/daemon_rows.py), written by the daemon's
supervisor and read by the API, through one connection behind a lock.

Whoever holds a Registry owns the store's runs (the daemon, or `simguard restore` and `audit`
when none runs). Beside the embedded store the data directory's lock says so
(service/data_lock.py); on the cluster store, which daemons on other hosts may reach, the
Registry's connection holds a PostgreSQL advisory lock for as long as it is open."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from service.errors import Conflict, RunNotFound
from service.storage import daemon_rows
from service.storage.daemon_rows import SAMPLE_FIELDS, RunRecord
from service.storage.location import DAEMON_DB_NAME, StoreLocation, as_location

DB_NAME = DAEMON_DB_NAME
ACTIVE = ("pending", "running", "paused")
DAEMON_LOCK = "daemon"  # the cluster store's owner (PostgreSQL advisory lock)
__all__ = ["ACTIVE", "DB_NAME", "SAMPLE_FIELDS", "Registry", "RunRecord"]
T = TypeVar("T")


class Registry:
    """Thread-safe: one connection behind a lock (the supervisor writes, API handlers read)."""

    def __init__(self, where: StoreLocation | str | Path) -> None:
        where = as_location(where)
        self._db = where.daemon_rows()
        self._release: Callable[[], None] = lambda: None
        if where.clustered:
            from service.storage.postgres import PostgresDatabase

            pg = self._db
            assert isinstance(pg, PostgresDatabase)
            if not pg.try_lock(DAEMON_LOCK):
                pg.close()
                raise Conflict(f"database {where.describe()} is in use by another simguard "
                               f"daemon or command; stop it first, or use another database")
            self._release = lambda: pg.unlock(DAEMON_LOCK)
        self._lock = threading.Lock()
        self.version = 0  # bumped by every write: readers cache what they built from it

    def close(self) -> None:
        with self._lock:
            self._release()  # before the connection goes (see Storage.close)
            self._db.close()

    def _read(self, query: Callable[..., T], *args: Any) -> T:
        with self._lock:
            return query(self._db, *args)

    def _write(self, query: Callable[..., None], *args: Any) -> None:
        with self._lock:
            self.version += 1
            query(self._db, *args)

    def add(self, run_id: str, total_frames: int | None, memory_bytes: int) -> None:
        self._write(daemon_rows.add, run_id, total_frames, memory_bytes)

    def get(self, run_id: str) -> RunRecord:
        rec = self._read(daemon_rows.get, run_id)
        if rec is None:
            raise RunNotFound(run_id)
        return rec

    def require(self, run_id: str) -> None:
        """RunNotFound unless the run exists (cheaper than `get` for pollers)."""
        if not self._read(daemon_rows.exists, run_id):
            raise RunNotFound(run_id)

    def all(self) -> list[RunRecord]:
        return self._read(daemon_rows.all_records)

    def tombstoned(self) -> list[str]:
        """Runs an older version only marked deleted (it kept their rows and files)."""
        return self._read(daemon_rows.tombstoned)

    def set_state(self, run_id: str, state: str, error: str | None = None) -> None:
        self._write(daemon_rows.set_state, run_id, state, error)

    def set_status(self, run_id: str, status: dict[str, Any]) -> None:
        self._write(daemon_rows.set_status, run_id, status)

    def delete(self, run_id: str) -> None:
        self._write(daemon_rows.delete, run_id)

    def add_samples(self, run_id: str, samples: list[dict[str, Any]]) -> None:
        self._write(daemon_rows.add_samples, run_id, samples)

    def truncate_samples(self, run_id: str, after_frame: int) -> None:
        """A restore moved the run back: the curve past its new frame is no longer history."""
        self._write(daemon_rows.truncate_samples, run_id, after_frame)

    def samples(self, run_id: str, since: int, limit: int) -> list[dict[str, Any]]:
        return self._read(daemon_rows.samples, run_id, since, limit)
