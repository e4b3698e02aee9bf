"""The daemon's records in a store (daemon.db beside the embedded store, the same PostgreSQL
database as the cluster store): each run's state, error and frame budget, its last reported
status, and the sampled training curve (loss, fps), which the Run store does not keep."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

from service.storage.sql import Database, Row

SAMPLE_FIELDS = ("frame", "episode", "episode_return", "loss", "epsilon", "fps", "t")
RECORD_COLS = "id, state, error, total_frames, memory_bytes, created, updated, status"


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


def _record(r: Row) -> RunRecord:
    return RunRecord(r[0], r[1], r[2], r[3], r[4], r[5], r[6], json.loads(r[7]))


def add(db: Database, run_id: str, total_frames: int | None, memory_bytes: int) -> None:
    now = time.time()
    db.run("INSERT INTO daemon_runs (id, state, total_frames, memory_bytes, created, updated) "
           "VALUES (?, 'pending', ?, ?, ?, ?)", (run_id, total_frames, memory_bytes, now, now))


def get(db: Database, run_id: str) -> RunRecord | None:
    rows = db.rows(f"SELECT {RECORD_COLS} FROM daemon_runs WHERE id=? AND deleted=0", (run_id,))
    return _record(rows[0]) if rows else None


def exists(db: Database, run_id: str) -> bool:
    return bool(db.rows("SELECT 1 FROM daemon_runs WHERE id=? AND deleted=0", (run_id,)))


def all_records(db: Database) -> list[RunRecord]:
    return [_record(r) for r in db.rows(f"SELECT {RECORD_COLS} FROM daemon_runs WHERE "
                                        "deleted=0 ORDER BY created, id")]


def tombstoned(db: Database) -> list[str]:
    """Runs an older version only marked deleted (it kept their rows and files)."""
    return [r[0] for r in db.rows("SELECT id FROM daemon_runs WHERE deleted=1 ORDER BY id")]


def set_state(db: Database, run_id: str, state: str, error: str | None) -> None:
    db.run("UPDATE daemon_runs SET state=?, error=?, updated=? WHERE id=?",
           (state, error, time.time(), run_id))


def set_status(db: Database, run_id: str, status: dict[str, Any]) -> None:
    db.run("UPDATE daemon_runs SET status=?, updated=? WHERE id=?",
           (json.dumps(status), time.time(), run_id))


def delete(db: Database, run_id: str) -> None:
    with db.transaction():
        db.run("DELETE FROM samples WHERE run_id=?", (run_id,))
        db.run("DELETE FROM daemon_runs WHERE id=?", (run_id,))


def add_samples(db: Database, run_id: str, samples: list[dict[str, Any]]) -> None:
    db.many(f"INSERT INTO samples (run_id, {', '.join(SAMPLE_FIELDS)}) VALUES "
            f"(?{', ?' * len(SAMPLE_FIELDS)})",
            [(run_id, *(s[k] for k in SAMPLE_FIELDS)) for s in samples])


def truncate_samples(db: Database, run_id: str, after_frame: int) -> None:
    db.run("DELETE FROM samples WHERE run_id=? AND frame>?", (run_id, after_frame))


def samples(db: Database, run_id: str, since: int, limit: int) -> list[dict[str, Any]]:
    rows = db.rows(f"SELECT {', '.join(SAMPLE_FIELDS)} FROM samples WHERE run_id=? AND "
                   "frame>? ORDER BY frame LIMIT ?", (run_id, since, limit))
    return [dict(zip(SAMPLE_FIELDS, r, strict=True)) for r in rows]


def listing(db: Database) -> dict[str, tuple[str, str | None, bool, dict[str, Any]]]:
    """{run id: (state, error, deleted, last reported status)} of every run the daemon has."""
    rows = db.rows("SELECT id, state, error, deleted, status FROM daemon_runs")
    return {r[0]: (r[1], r[2], bool(r[3]), json.loads(r[4] or "{}")) for r in rows}
