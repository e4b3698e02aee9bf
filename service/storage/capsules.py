"""A run's violation capsules in its storage: checksummed files under `capsules/` and one row
per violation they show, bounded in number and in bytes (the newest are kept).

A capsule the guard finishes is queued; the next commit writes the newest `capsule_max` queued
(a run with a violation every step writes no file the retention would drop at once) and
commits their rows, which name the violations of the capsule's step by their ids: the oldest
committed violations of that frame and detector not yet shown by a capsule (a rollback can
make a frame number happen twice: the first capsule shows the first).
SQLite readers (the API) use `capsule_row` and `read_capsule_bytes` alone: no torch."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from detectors.capsule import Capsule
from service.errors import CapsuleNotFound
from service.storage import files
from service.storage.capsule_file import decode_capsule, encode_capsule
from service.storage.db import FileRow

if TYPE_CHECKING:
    from service.storage.store import Storage

CAPSULE_DIR = "capsules"
KIND = "capsules"  # the pending kind in Storage
# Capsules may take at most this fraction of a run's retention budget; checkpoints, blocks
# and weights (what restores need) keep the rest.
BUDGET_SHARE = 0.25


@dataclass(frozen=True)
class CapsuleRow:
    """A stored capsule as one violation's row names it."""

    violation_id: int
    frame: int
    first_frame: int
    steps: int
    at: int
    complete: bool
    file: FileRow


@dataclass(frozen=True)
class PendingCapsule:
    """A capsule file written, its rows not yet committed."""

    frame: int
    detectors: tuple[str, ...]
    first_frame: int
    steps: int
    at: int
    complete: bool
    file: FileRow


def put_capsule(st: Storage, capsule: Capsule, keep: int) -> None:
    """Queue `capsule` for the next commit, keeping the newest `keep` queued."""
    st.capsule_queue.append(capsule)
    del st.capsule_queue[:max(len(st.capsule_queue) - keep, 0)]


def write_queued(st: Storage) -> None:
    """At the start of a commit: the queued capsules' files, their rows pending."""
    queued, st.capsule_queue = st.capsule_queue, []
    for capsule in queued:
        _write(st, capsule)


def _write(st: Storage, capsule: Capsule) -> PendingCapsule:
    (st.root / CAPSULE_DIR).mkdir(exist_ok=True)  # runs stored before capsules have none
    f = st.write_file(CAPSULE_DIR, f"v{capsule.frame:010d}", encode_capsule(capsule))
    pending = PendingCapsule(capsule.frame, tuple(v.detector for v in capsule.violations),
                             capsule.first_frame, capsule.steps, capsule.at, capsule.complete,
                             f)
    st.add_pending(KIND, pending)
    return pending


def insert_rows(conn: sqlite3.Connection, run_id: str, p: PendingCapsule) -> list[int]:
    """Inside the commit's transaction, after its violations: the rows of `p`; the ids of the
    violations it shows (none: its file is not needed)."""
    free = conn.execute(
        "SELECT id, detector FROM violations WHERE run_id=? AND frame=? AND id NOT IN "
        "(SELECT violation_id FROM capsules WHERE run_id=?) ORDER BY id",
        (run_id, p.frame, run_id)).fetchall()
    ids: list[int] = []
    for name in p.detectors:
        match = next((i for i, d in free if d == name and i not in ids), None)
        if match is not None:
            ids.append(match)
    conn.executemany("INSERT INTO capsules VALUES (?,?,?,?,?,?,?,?,?,?)",
                     [(run_id, i, p.frame, p.first_frame, p.steps, p.at, int(p.complete),
                       p.file.path, p.file.sha256, p.file.bytes) for i in ids])
    return ids


def _row(r: tuple[int, int, int, int, int, int, str, str, int]) -> CapsuleRow:
    return CapsuleRow(r[0], r[1], r[2], r[3], r[4], bool(r[5]), FileRow(r[6], r[7], r[8]))


def capsule_row(conn: sqlite3.Connection, run_id: str, violation_id: int) -> CapsuleRow:
    r = conn.execute("SELECT violation_id, frame, first_frame, steps, at, complete, path, "
                     "sha256, bytes FROM capsules WHERE run_id=? AND violation_id=?",
                     (run_id, violation_id)).fetchone()
    if r is not None:
        return _row(r)
    known = conn.execute("SELECT 1 FROM violations WHERE run_id=? AND id=?",
                         (run_id, violation_id)).fetchone()
    raise CapsuleNotFound(run_id, violation_id, "no capsule stored for it (the run keeps the "
                          "newest capsule_max, within its retention budget)" if known else
                          "no such violation")


def read_capsule_bytes(root: Path, row: CapsuleRow) -> bytes:
    """The capsule file's bytes, verified against its row (CorruptFile naming the path)."""
    return files.read_verified(root / row.file.path, row.file.sha256, row.file.bytes)


def read_capsule(root: Path, row: CapsuleRow) -> Capsule:
    return decode_capsule(read_capsule_bytes(root, row), str(root / row.file.path))


def capsule_bytes(conn: sqlite3.Connection, run_id: str) -> int:
    r = conn.execute("SELECT COALESCE(SUM(bytes), 0) FROM (SELECT DISTINCT path, bytes FROM "
                     "capsules WHERE run_id=?)", (run_id,)).fetchone()
    return int(r[0])


def remove_orphans(st: Storage) -> None:
    """Capsule files no row names (written, the commit never came): removed on open."""
    folder = st.root / CAPSULE_DIR
    if not folder.is_dir():
        return
    known = {r[0] for r in st.conn.execute("SELECT DISTINCT path FROM capsules WHERE "
                                           "run_id=?", (st.run_id,))}
    files.unlink_quietly([p for p in folder.iterdir() if f"{CAPSULE_DIR}/{p.name}" not in known])


def trim(st: Storage, max_count: int, budget: int) -> None:
    """Keep the newest `max_count` capsule files within BUDGET_SHARE of `budget` bytes."""
    q, run = st.conn.execute, st.run_id
    stored = q("SELECT path, MAX(bytes), MAX(violation_id) AS newest FROM capsules WHERE "
               "run_id=? GROUP BY path ORDER BY newest DESC", (run,)).fetchall()
    allowed, used, kept = int(budget * BUDGET_SHARE), 0, 0
    doomed: list[str] = []
    for path, size, _ in stored:
        if kept < max_count and used + size <= allowed:
            kept, used = kept + 1, used + size
        else:
            doomed.append(path)
    if not doomed:
        return
    q("BEGIN IMMEDIATE")
    try:
        st.conn.executemany("DELETE FROM capsules WHERE run_id=? AND path=?",
                            [(run, p) for p in doomed])
        q("COMMIT")
    except BaseException:
        q("ROLLBACK")
        raise
    files.unlink_quietly([st.root / p for p in doomed])
