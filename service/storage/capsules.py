"""A run's violation capsules in its storage: checksummed files under `capsules/` and one row
per violation they show, bounded in number and in bytes (the newest are kept).

A capsule the guard finishes is queued; the next commit writes the newest `capsule_max` queued
(a run with a violation every step writes no file the retention would drop at once) and
commits their rows, which name the violations of the capsule's step by their ids: the oldest
committed violations of that frame and detector not yet shown by a capsule (a rollback can
make a frame number happen twice: the first capsule shows the first).
Readers of the rows alone (the API) use `capsule_row` and a blob store: no torch."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from detectors.capsule import Capsule
from service.errors import CapsuleNotFound
from service.storage.blobs import CAPSULES, BlobStore
from service.storage.capsule_file import decode_capsule, encode_capsule
from service.storage.db import FileRow
from service.storage.sql import Database

if TYPE_CHECKING:
    from service.storage.store import Storage

CAPSULE_DIR = CAPSULES
KIND = CAPSULES  # the pending kind in Storage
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
    f = st.write_file(CAPSULE_DIR, f"v{capsule.frame:010d}", encode_capsule(capsule))
    pending = PendingCapsule(capsule.frame, tuple(v.detector for v in capsule.violations),
                             capsule.first_frame, capsule.steps, capsule.at, capsule.complete,
                             f)
    st.add_pending(KIND, pending)
    return pending


def insert_rows(db: Database, run_id: str, p: PendingCapsule) -> list[int]:
    """Inside the commit's transaction, after its violations: the rows of `p`; the ids of the
    violations it shows (none: its file is not needed)."""
    free = db.rows(
        "SELECT id, detector FROM violations WHERE run_id=? AND frame=? AND id NOT IN "
        "(SELECT violation_id FROM capsules WHERE run_id=?) ORDER BY id",
        (run_id, p.frame, run_id))
    ids: list[int] = []
    for name in p.detectors:
        match = next((i for i, d in free if d == name and i not in ids), None)
        if match is not None:
            ids.append(match)
    db.many("INSERT INTO capsules (run_id, violation_id, frame, first_frame, steps, at, "
            "complete, path, sha256, bytes) VALUES (?,?,?,?,?,?,?,?,?,?)",
            [(run_id, i, p.frame, p.first_frame, p.steps, p.at, int(p.complete),
              p.file.path, p.file.sha256, p.file.bytes) for i in ids])
    return ids


def _row(r: tuple[int, int, int, int, int, int, str, str, int]) -> CapsuleRow:
    return CapsuleRow(r[0], r[1], r[2], r[3], r[4], bool(r[5]), FileRow(r[6], r[7], r[8]))


def capsule_row(db: Database, run_id: str, violation_id: int) -> CapsuleRow:
    found = db.rows("SELECT violation_id, frame, first_frame, steps, at, complete, path, "
                    "sha256, bytes FROM capsules WHERE run_id=? AND violation_id=?",
                    (run_id, violation_id))
    if found:
        return _row(found[0])
    known = db.rows("SELECT 1 FROM violations WHERE run_id=? AND id=?", (run_id, violation_id))
    raise CapsuleNotFound(run_id, violation_id, "no capsule stored for it (the run keeps the "
                          "newest capsule_max, within its retention budget)" if known else
                          "no such violation")


def read_capsule(blobs: BlobStore, row: CapsuleRow) -> Capsule:
    """The capsule, its blob verified against its row (CorruptFile naming it)."""
    return decode_capsule(blobs.read(row.file), blobs.name(row.file.path))


def capsule_bytes(db: Database, run_id: str) -> int:
    found = db.rows("SELECT COALESCE(SUM(bytes), 0) FROM (SELECT DISTINCT path, bytes FROM "
                    "capsules WHERE run_id=?) AS distinct_files", (run_id,))
    return int(found[0][0])


def capsule_paths(db: Database, run_id: str) -> set[str]:
    return {r[0] for r in db.rows("SELECT DISTINCT path FROM capsules WHERE run_id=?",
                                  (run_id,))}


def trim(st: Storage, max_count: int, budget: int) -> None:
    """Keep the newest `max_count` capsule files within BUDGET_SHARE of `budget` bytes."""
    stored = st.db.rows("SELECT path, MAX(bytes), MAX(violation_id) AS newest FROM capsules "
                        "WHERE run_id=? GROUP BY path ORDER BY newest DESC", (st.run_id,))
    allowed, used, kept = int(budget * BUDGET_SHARE), 0, 0
    doomed: list[str] = []
    for path, size, _ in stored:
        if kept < max_count and used + size <= allowed:
            kept, used = kept + 1, used + size
        else:
            doomed.append(path)
    if not doomed:
        return
    with st.forgetting(doomed) as db:
        db.many("DELETE FROM capsules WHERE run_id=? AND path=?",
                [(st.run_id, p) for p in doomed])
