"""A run's history as typed records: its progress, and the violations and restores its store
recorded (read from SQLite, never written here)."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass

from detectors import Violation
from service.restore.report import RestoreReport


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
