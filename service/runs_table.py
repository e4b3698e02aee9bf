"""The runs of a data directory as `simguard runs` lists them, read-only from the two SQLite
files: the Run store's facts (simguard.db) and, for the daemon's runs, the state the daemon
records (daemon.db), the same one its API shows. Listing runs reads SQLite only: it must not
load torch or mujoco."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.daemon.registry import DB_NAME as DAEMON_DB
from service.storage.db import DB_NAME as STORE_DB

LIVE = ("running", "paused")  # states in which the daemon has a worker holding the run
# (state, error, deleted, last reported status) of a run the daemon has
DaemonRecord = tuple[str, str | None, bool, dict[str, Any]]


@dataclass(frozen=True)
class RunRow:
    id: str
    env_id: str
    frame: int
    state: str  # the daemon's; for a run it never had, the store's: open or closed
    error: str | None
    checkpoints: int
    oldest_checkpoint: int | None
    violations: int
    restores: int


def _read_only(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"file:{path}?mode=ro", uri=True)


def _daemon_records(data_dir: Path) -> dict[str, DaemonRecord]:
    path = data_dir / DAEMON_DB
    if not path.exists():
        return {}
    conn = _read_only(path)
    try:
        rows = conn.execute("SELECT id, state, error, deleted, status FROM daemon_runs")
        return {r[0]: (r[1], r[2], bool(r[3]), json.loads(r[4] or "{}")) for r in rows}
    finally:
        conn.close()


def list_runs(data_dir: Path) -> list[RunRow]:
    """One row per run, oldest first, without opening (or locking) any run. A run the daemon
    deleted (or marked deleted) is left out, as the API leaves it out."""
    db = data_dir / STORE_DB
    if not db.exists():
        return []
    daemon = _daemon_records(data_dir)
    conn = _read_only(db)
    try:
        rows = conn.execute(
            "SELECT r.id, r.env_id, r.frame, r.status, "
            "(SELECT COUNT(*) FROM checkpoints c WHERE c.run_id=r.id), "
            "(SELECT MIN(frame) FROM checkpoints c WHERE c.run_id=r.id), "
            "(SELECT COUNT(*) FROM violations v WHERE v.run_id=r.id), "
            "(SELECT COUNT(*) FROM restores s WHERE s.run_id=r.id) "
            "FROM runs r ORDER BY r.created").fetchall()
    finally:
        conn.close()
    out = []
    for run_id, env_id, durable_frame, store_status, *counts in rows:
        state, error, deleted, status = daemon.get(run_id, (store_status, None, False, {}))
        if deleted:
            continue
        frame = durable_frame
        # A worker holds the run (the store says open): its last report is newer than the
        # durable frame, as the API's live frame is. Otherwise the durable frame is the truth.
        if run_id in daemon and state in LIVE and store_status == "open":
            frame = int(status.get("frame", durable_frame))
        out.append(RunRow(run_id, env_id, frame, state, error, *counts))
    return out


def table(rows: list[RunRow]) -> str:
    head = ["run", "env", "frame", "state", "checkpoints", "oldest", "violations", "restores"]
    with_error = any(r.error for r in rows)
    if with_error:
        head.append("error")
    body = []
    for r in rows:
        cells = [r.id, r.env_id, r.frame, r.state, r.checkpoints,
                 "-" if r.oldest_checkpoint is None else r.oldest_checkpoint, r.violations,
                 r.restores]
        if with_error:
            cells.append(" ".join((r.error or "").split()))
        body.append([str(c) for c in cells])
    grid = [head, *body]
    widths = [max(len(row[i]) for row in grid) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
                     for row in grid)
