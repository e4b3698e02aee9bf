"""The SQLite schema (WAL) and the row records read from it."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path

DB_NAME = "simguard.db"
SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY, env_id TEXT NOT NULL, created REAL NOT NULL, config TEXT NOT NULL,
    frame INTEGER NOT NULL DEFAULT 0, pending_reseed INTEGER, status TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS checkpoints (
    run_id TEXT NOT NULL, frame INTEGER NOT NULL, added INTEGER NOT NULL,
    size INTEGER NOT NULL, digest TEXT NOT NULL, path TEXT NOT NULL, sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL, reason TEXT NOT NULL, created REAL NOT NULL,
    PRIMARY KEY (run_id, frame));
CREATE TABLE IF NOT EXISTS blocks (
    run_id TEXT NOT NULL, idx INTEGER NOT NULL, seq_lo INTEGER NOT NULL,
    seq_hi INTEGER NOT NULL, frame_lo INTEGER NOT NULL, frame_hi INTEGER NOT NULL,
    path TEXT NOT NULL, sha256 TEXT NOT NULL, bytes INTEGER NOT NULL,
    PRIMARY KEY (run_id, idx));
CREATE TABLE IF NOT EXISTS weights (
    run_id TEXT NOT NULL, idx INTEGER NOT NULL, path TEXT NOT NULL, sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL, PRIMARY KEY (run_id, idx));
CREATE TABLE IF NOT EXISTS violations (
    id INTEGER PRIMARY KEY AUTOINCREMENT, run_id TEXT NOT NULL, frame INTEGER NOT NULL,
    episode INTEGER NOT NULL, detector TEXT NOT NULL, severity REAL, message TEXT NOT NULL,
    evidence TEXT NOT NULL, action TEXT NOT NULL, restore_id INTEGER, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS restores (
    id INTEGER PRIMARY KEY AUTOINCREMENT, run_id TEXT NOT NULL, created REAL NOT NULL,
    reason TEXT NOT NULL, violation_id INTEGER, mode TEXT NOT NULL,
    target_frame INTEGER NOT NULL, checkpoint_frame INTEGER, paper_case INTEGER,
    frame_before INTEGER NOT NULL, frame_after INTEGER NOT NULL,
    frames_discarded INTEGER NOT NULL, quarantined INTEGER NOT NULL,
    weights_source TEXT NOT NULL, seconds REAL NOT NULL, reseed INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS metrics (
    run_id TEXT NOT NULL, frame INTEGER NOT NULL, episode INTEGER NOT NULL,
    episode_return REAL NOT NULL, length INTEGER NOT NULL, epsilon REAL NOT NULL);
CREATE TABLE IF NOT EXISTS quarantine (
    id INTEGER PRIMARY KEY AUTOINCREMENT, run_id TEXT NOT NULL, frame INTEGER NOT NULL,
    episode INTEGER NOT NULL, reason TEXT NOT NULL, restore_id INTEGER, data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS episodes (
    run_id TEXT NOT NULL, episode INTEGER NOT NULL, first_frame INTEGER NOT NULL,
    seed INTEGER NOT NULL, PRIMARY KEY (run_id, episode));
CREATE TABLE IF NOT EXISTS capsules (
    run_id TEXT NOT NULL, violation_id INTEGER NOT NULL, frame INTEGER NOT NULL,
    first_frame INTEGER NOT NULL, steps INTEGER NOT NULL, at INTEGER NOT NULL,
    complete INTEGER NOT NULL, path TEXT NOT NULL, sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL, PRIMARY KEY (run_id, violation_id));
CREATE INDEX IF NOT EXISTS violations_run ON violations (run_id, frame);
CREATE INDEX IF NOT EXISTS metrics_run ON metrics (run_id, frame);
"""


def connect(path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(path, isolation_level=None, timeout=30.0)
    conn.execute("PRAGMA journal_mode=WAL")
    # FULL: a commit that returned is on disk; commits happen once per block, so it is cheap.
    conn.execute("PRAGMA synchronous=FULL")
    conn.execute("PRAGMA foreign_keys=ON")
    conn.executescript(SCHEMA)
    return conn


@dataclass(frozen=True)
class FileRow:
    path: str
    sha256: str
    bytes: int


@dataclass(frozen=True)
class CheckpointRow:
    """A checkpoint at `frame`; the replay memory then held seq [added - size, added)."""

    frame: int
    added: int
    size: int
    digest: str
    file: FileRow
    reason: str

    @property
    def start(self) -> int:
        return self.added - self.size


@dataclass(frozen=True)
class BlockRow:
    idx: int
    seq_lo: int
    seq_hi: int
    frame_lo: int
    frame_hi: int
    file: FileRow


@dataclass(frozen=True)
class WeightsRow:
    """W_idx: policy weights taken as block idx began to be evicted (W_0: initial weights)."""

    idx: int
    file: FileRow
