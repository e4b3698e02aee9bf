"""Deleting a run from the store: its rows (and, in PostgreSQL, its blobs) in one transaction,
then (embedded store) its directory.

Crash safety of the embedded store: a `deleting` marker is made durable in the run's directory
before any row goes. A crash before the rows' transaction leaves the run whole (the marker
alone changes nothing and a second delete finishes the job); a crash after it leaves a
directory with the marker and no row, which `sweep_deleted` removes on the daemon's next
start. The cluster store has nothing to sweep: its blobs go in the rows' transaction.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from service.errors import Conflict
from service.storage import files, queries
from service.storage.location import StoreLocation, as_location

MARKER = "deleting"
RUN_TABLES = ("checkpoints", "blocks", "weights", "violations", "restores", "metrics",
              "quarantine", "episodes", "capsules")


def _dir_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def delete_run(where: StoreLocation | str | Path, run_id: str) -> int:
    """Remove every row and blob of a run that no process has open; the bytes freed.

    NotFound when there is no such run, Conflict when a process has it open."""
    from service.storage.store import Storage

    storage, _, _ = Storage.open(where, run_id)  # holds the run's lock until the end
    try:
        if storage.where.clustered:
            freed = storage.total_bytes()
        else:
            freed = _dir_bytes(storage.root)
            files.atomic_write(storage.root / MARKER, b"")
        with storage.db.transaction():
            for table in RUN_TABLES:  # table: one of RUN_TABLES
                storage.db.run(f"DELETE FROM {table} WHERE run_id=?", (run_id,))
            storage.db.run("DELETE FROM runs WHERE id=?", (run_id,))
            storage.blobs.destroy()  # PostgreSQL's blobs; the directory goes in discard
    except BaseException:
        storage.close()
        raise
    storage.discard()  # closes, unlocks and removes the directory
    return freed


def sweep_deleted(where: StoreLocation | str | Path) -> list[str]:
    """Remove the directories of deletions a crash interrupted after their rows were gone.

    Runs at every daemon start: the store (and torch with it) is imported only when there is
    something to sweep, so that the daemon serves without waiting for torch."""
    where = as_location(where)
    runs = where.data_dir / "runs"
    if where.clustered or not where.store_exists() or not runs.is_dir():
        return []
    db = where.store_rows()
    try:
        known = queries.run_ids(db)
    finally:
        db.close()
    swept = []
    for root in sorted(runs.iterdir()):
        if root.name in known or not (root / MARKER).exists():
            continue
        from service.storage.store import lock_run_dir

        try:
            os.close(lock_run_dir(root))
        except Conflict:
            continue
        shutil.rmtree(root)
        swept.append(root.name)
    return swept
