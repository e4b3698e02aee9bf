"""Read-side records of a run: its progress, stored violations and restores."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path

from detectors import Violation
from service.errors import NotFound
from service.restore.report import RestoreReport
from service.storage.db import DB_NAME


@dataclass(frozen=True)
class Progress:
    """Where a run stands now, as a supervisor reports it."""

    frame: int
    episodes: int
    updates: int
    last_return: float | None  # of the newest finished episode
    loss: float | None
    epsilon: float
    replay_window: tuple[int, int] | None  # oldest and newest frame held
    replay_size: int
    replay_capacity: int
    episode_ended: bool  # the newest step ended its episode (or began none yet)


@dataclass(frozen=True)
class StoredViolation:
    id: int
    episode: int
    action: str  # the on_violation policy applied: rollback, quarantine or alert
    restore_id: int | None  # the restore that discarded its frame, if any
    violation: Violation

    @property
    def frame(self) -> int:
        return self.violation.frame


def read_violations(conn: sqlite3.Connection, run_id: str) -> list[StoredViolation]:
    rows = conn.execute(
        "SELECT id, frame, episode, detector, severity, message, evidence, action, restore_id "
        "FROM violations WHERE run_id=? ORDER BY id", (run_id,))
    return [StoredViolation(r[0], r[2], r[7], r[8], Violation(
        detector=r[3], frame=r[1], severity=float("inf") if r[4] is None else r[4],
        message=r[5], evidence=json.loads(r[6]))) for r in rows]


def read_restores(conn: sqlite3.Connection, run_id: str) -> list[RestoreReport]:
    rows = conn.execute(
        "SELECT id, mode, reason, violation_id, target_frame, checkpoint_frame, paper_case, "
        "frame_before, frame_after, frames_discarded, quarantined, weights_source, seconds, "
        "reseed FROM restores WHERE run_id=? ORDER BY id", (run_id,))
    return [RestoreReport(*r) for r in rows]


def list_runs(data_dir: Path) -> list[tuple[object, ...]]:
    """One row per run, read without opening (or locking) any run."""
    db = data_dir / DB_NAME
    if not db.exists():
        raise NotFound(f"no simguard data directory at {data_dir}")
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return conn.execute(
            "SELECT r.id, r.env_id, r.frame, r.status, "
            "(SELECT COUNT(*) FROM checkpoints c WHERE c.run_id=r.id), "
            "(SELECT MIN(frame) FROM checkpoints c WHERE c.run_id=r.id), "
            "(SELECT COUNT(*) FROM violations v WHERE v.run_id=r.id), "
            "(SELECT COUNT(*) FROM restores s WHERE s.run_id=r.id) "
            "FROM runs r ORDER BY r.created").fetchall()
    finally:
        conn.close()
