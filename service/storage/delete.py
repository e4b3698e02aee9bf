"""Deleting a run from the store: its rows in one transaction, then its directory.

Crash safety: a `deleting` marker is made durable in the run's directory before any row goes.
A crash before the rows' transaction leaves the run whole (the marker alone changes nothing and
a second delete finishes the job); a crash after it leaves a directory with the marker and no
row, which `sweep_deleted` removes on the daemon's next start.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from service.errors import Conflict
from service.storage import files
from service.storage.db import DB_NAME, connect

MARKER = "deleting"
RUN_TABLES = ("checkpoints", "blocks", "weights", "violations", "restores", "metrics",
              "quarantine", "episodes", "capsules")


def _dir_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def delete_run(data_dir: Path, run_id: str) -> int:
    """Remove every row and file of a run that no process has open; the bytes freed.

    NotFound when there is no such run, Conflict when a process has it open."""
    from service.storage.store import Storage

    storage, _, _ = Storage.open(data_dir, run_id)  # holds the run's lock until the end
    try:
        freed = _dir_bytes(storage.root)
        files.atomic_write(storage.root / MARKER, b"")
        q = storage.conn.execute
        q("BEGIN IMMEDIATE")
        try:
            for table in RUN_TABLES:
                q(f"DELETE FROM {table} WHERE run_id=?", (run_id,))  # table: one of RUN_TABLES
            q("DELETE FROM runs WHERE id=?", (run_id,))
            q("COMMIT")
        except BaseException:
            q("ROLLBACK")
            raise
    except BaseException:
        storage.close()
        raise
    storage.discard()  # closes, unlocks and removes the directory
    return freed


def sweep_deleted(data_dir: Path) -> list[str]:
    """Remove the directories of deletions a crash interrupted after their rows were gone.

    Runs at every daemon start: the store (and torch with it) is imported only when there is
    something to sweep, so that the daemon serves without waiting for torch."""
    runs = data_dir / "runs"
    if not (data_dir / DB_NAME).exists() or not runs.is_dir():
        return []
    conn = connect(data_dir / DB_NAME)
    try:
        known = {r[0] for r in conn.execute("SELECT id FROM runs")}
    finally:
        conn.close()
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
