"""The daemon's own records in the data directory (daemon.db, SQLite WAL): each run's state,
error and frame budget, its last reported status, and the sampled training curve (loss, fps),
which the Run store does not keep. Written by the daemon's supervisor, read by the API."""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.errors import RunNotFound

DB_NAME = "daemon.db"
SCHEMA = """
CREATE TABLE IF NOT EXISTS daemon_runs (
    id TEXT PRIMARY KEY, state TEXT NOT NULL, error TEXT, total_frames INTEGER,
    memory_bytes INTEGER NOT NULL, created REAL NOT NULL, updated REAL NOT NULL,
    status TEXT NOT NULL DEFAULT '{}', deleted INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS samples (
    run_id TEXT NOT NULL, frame INTEGER NOT NULL, episode INTEGER NOT NULL,
    episode_return REAL, loss REAL, epsilon REAL NOT NULL, fps REAL NOT NULL, t REAL NOT NULL);
CREATE INDEX IF NOT EXISTS samples_run ON samples (run_id, frame);
"""
SAMPLE_FIELDS = ("frame", "episode", "episode_return", "loss", "epsilon", "fps", "t")
ACTIVE = ("pending", "running", "paused")


@dataclass(frozen=True)
class RunRecord:
    id: str
    state: str
    error: str | None
    total_frames: int | None
    memory_bytes: int
    created: float
    updated: float
    status: dict[str, Any]


class Registry:
    """Thread-safe: one connection behind a lock (the supervisor writes, API handlers read)."""

    def __init__(self, data_dir: Path) -> None:
        data_dir.mkdir(parents=True, exist_ok=True)
        self._conn = sqlite3.connect(data_dir / DB_NAME, isolation_level=None,
                                     check_same_thread=False, timeout=30.0)
        self._conn.execute("PRAGMA journal_mode=WAL")
        # No fsync per status write (the lock would be held through it and stall API reads);
        # WAL keeps the file consistent, an OS crash may lose the last reports. What must
        # survive (checkpoints) lives in the Run store, which syncs every commit.
        self._conn.execute("PRAGMA synchronous=NORMAL")
        self._conn.executescript(SCHEMA)
        self._lock = threading.Lock()
        self.version = 0  # bumped by every write: readers cache what they built from it

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def _q(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        with self._lock:
            if not sql.startswith("SELECT"):
                self.version += 1
            return self._conn.execute(sql, args).fetchall()

    def add(self, run_id: str, total_frames: int | None, memory_bytes: int) -> None:
        now = time.time()
        self._q("INSERT INTO daemon_runs (id, state, total_frames, memory_bytes, created, "
                "updated) VALUES (?, 'pending', ?, ?, ?, ?)",
                (run_id, total_frames, memory_bytes, now, now))

    def get(self, run_id: str) -> RunRecord:
        rows = self._q("SELECT id, state, error, total_frames, memory_bytes, created, updated, "
                       "status FROM daemon_runs WHERE id=? AND deleted=0", (run_id,))
        if not rows:
            raise RunNotFound(run_id)
        return _record(rows[0])

    def require(self, run_id: str) -> None:
        """RunNotFound unless the run exists (cheaper than `get` for pollers)."""
        if not self._q("SELECT 1 FROM daemon_runs WHERE id=? AND deleted=0", (run_id,)):
            raise RunNotFound(run_id)

    def all(self) -> list[RunRecord]:
        rows = self._q("SELECT id, state, error, total_frames, memory_bytes, created, updated, "
                       "status FROM daemon_runs WHERE deleted=0 ORDER BY created, id")
        return [_record(r) for r in rows]

    def tombstoned(self) -> list[str]:
        """Runs an older version only marked deleted (it kept their rows and files)."""
        return [r[0] for r in self._q("SELECT id FROM daemon_runs WHERE deleted=1 ORDER BY id")]

    def set_state(self, run_id: str, state: str, error: str | None = None) -> None:
        self._q("UPDATE daemon_runs SET state=?, error=?, updated=? WHERE id=?",
                (state, error, time.time(), run_id))

    def set_status(self, run_id: str, status: dict[str, Any]) -> None:
        self._q("UPDATE daemon_runs SET status=?, updated=? WHERE id=?",
                (json.dumps(status), time.time(), run_id))

    def delete(self, run_id: str) -> None:
        with self._lock:
            self.version += 1
            self._conn.execute("BEGIN")
            self._conn.execute("DELETE FROM samples WHERE run_id=?", (run_id,))
            self._conn.execute("DELETE FROM daemon_runs WHERE id=?", (run_id,))
            self._conn.execute("COMMIT")

    def add_samples(self, run_id: str, samples: list[dict[str, Any]]) -> None:
        rows = [(run_id, *(s[k] for k in SAMPLE_FIELDS)) for s in samples]
        with self._lock:
            self.version += 1
            self._conn.executemany("INSERT INTO samples VALUES (?,?,?,?,?,?,?,?)", rows)

    def truncate_samples(self, run_id: str, after_frame: int) -> None:
        """A restore moved the run back: the curve past its new frame is no longer history."""
        self._q("DELETE FROM samples WHERE run_id=? AND frame>?", (run_id, after_frame))

    def samples(self, run_id: str, since: int, limit: int) -> list[dict[str, Any]]:
        rows = self._q(f"SELECT {', '.join(SAMPLE_FIELDS)} FROM samples WHERE run_id=? AND "
                       "frame>? ORDER BY frame LIMIT ?", (run_id, since, limit))
        return [dict(zip(SAMPLE_FIELDS, r, strict=True)) for r in rows]


def _record(r: tuple[Any, ...]) -> RunRecord:
    return RunRecord(r[0], r[1], r[2], r[3], r[4], r[5], r[6], json.loads(r[7]))
