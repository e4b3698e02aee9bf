"""The runs of a store as `simguard runs` lists them, read-only: the Run store's facts and, for
the daemon's runs, the state the daemon records, the same one its API shows. Listing runs reads
rows only: it must not load torch or mujoco."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.storage import daemon_rows, queries
from service.storage.location import StoreLocation, as_location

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


def _daemon_records(where: StoreLocation) -> dict[str, DaemonRecord]:
    if not where.daemon_exists():
        return {}
    db = where.daemon_rows(read_only=True)
    try:
        return daemon_rows.listing(db)
    finally:
        db.close()


def list_runs(where: StoreLocation | str | Path) -> list[RunRow]:
    """One row per run, oldest first, without opening (or locking) any run. A run the daemon
    deleted (or marked deleted) is left out, as the API leaves it out."""
    where = as_location(where)
    if not where.store_exists():
        return []
    daemon = _daemon_records(where)
    db = where.store_rows(read_only=True)
    try:
        rows = queries.run_listing(db)
    finally:
        db.close()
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
