"""Read-only queries on a store's rows, for whoever reads without holding a run open (the API,
`simguard runs`, the audit, capsule replay) and for the run itself: its history as typed
records, counts, sizes and filters. No torch, and numpy only for `read_violations`: readers of
the rows alone must not pay for them."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from service.restore.report import RestoreReport
from service.storage.sql import Database

if TYPE_CHECKING:
    from service.history import StoredViolation

VIOLATION_COLS = ("id", "frame", "episode", "detector", "severity", "message", "evidence",
                  "action", "restore_id", "created")
CHECKPOINT_COLS = ("frame", "digest", "bytes", "reason", "created", "added", "size")
# the runs as `simguard runs` lists them: (id, env, durable frame, store status, checkpoints,
# oldest checkpoint, violations, restores)
RunListing = tuple[str, str, int, str, int, int | None, int, int]


def read_violations(db: Database, run_id: str) -> list[StoredViolation]:
    from detectors import Violation  # numpy: not for the readers of counts alone
    from service.history import StoredViolation

    rows = db.rows(
        "SELECT id, frame, episode, detector, severity, message, evidence, action, restore_id "
        "FROM violations WHERE run_id=? ORDER BY id", (run_id,))
    return [StoredViolation(r[0], r[2], r[7], r[8], Violation(
        detector=r[3], frame=r[1], severity=float("inf") if r[4] is None else r[4],
        message=r[5], evidence=json.loads(r[6]))) for r in rows]


def read_restores(db: Database, run_id: str) -> list[RestoreReport]:
    rows = db.rows(
        "SELECT id, mode, reason, violation_id, target_frame, checkpoint_frame, paper_case, "
        "frame_before, frame_after, frames_discarded, quarantined, weights_source, seconds, "
        "reseed FROM restores WHERE run_id=? ORDER BY id", (run_id,))
    return [RestoreReport(*r) for r in rows]


def restore_count(db: Database, run_id: str) -> int:
    return int(db.rows("SELECT COUNT(*) FROM restores WHERE run_id=?", (run_id,))[0][0])


def restore_counts(db: Database) -> dict[str, int]:
    return {r[0]: int(r[1]) for r in db.rows("SELECT run_id, COUNT(*) FROM restores "
                                              "GROUP BY run_id")}


def run_row(db: Database, run_id: str) -> tuple[str, str, int] | None:
    """(env_id, config JSON, durable frame)."""
    rows = db.rows("SELECT env_id, config, frame FROM runs WHERE id=?", (run_id,))
    return (rows[0][0], rows[0][1], int(rows[0][2])) if rows else None


def checkpoints(db: Database, run_id: str) -> list[dict[str, Any]]:
    rows = db.rows(f"SELECT {', '.join(CHECKPOINT_COLS)} FROM checkpoints WHERE run_id=? "
                   "ORDER BY frame", (run_id,))
    return [dict(zip(CHECKPOINT_COLS, r, strict=True)) for r in rows]


def checkpoint_summary(db: Database, run_id: str) -> tuple[int, int | None, int | None,
                                                             str | None]:
    """(count, oldest frame, newest frame, newest digest)."""
    count, lo, hi = db.rows("SELECT COUNT(*), MIN(frame), MAX(frame) FROM checkpoints WHERE "
                            "run_id=?", (run_id,))[0]
    digest = None
    if hi is not None:
        digest = db.rows("SELECT digest FROM checkpoints WHERE run_id=? AND frame=?",
                         (run_id, hi))[0][0]
    return int(count), lo, hi, digest


def storage_bytes(db: Database, run_id: str) -> int:
    """What the run's blobs take, as their rows record it."""
    args = (run_id, run_id, run_id)
    stored = int(db.rows("SELECT (SELECT COALESCE(SUM(bytes), 0) FROM checkpoints WHERE "
                         "run_id=?) + (SELECT COALESCE(SUM(bytes), 0) FROM blocks WHERE "
                         "run_id=?) + (SELECT COALESCE(SUM(bytes), 0) FROM weights WHERE "
                         "run_id=?)", args)[0][0])
    # a store no simguard with capsules has opened yet lacks the table (a read-only reader
    # cannot make it)
    if db.has_table("capsules"):
        stored += int(db.rows("SELECT COALESCE(SUM(bytes), 0) FROM (SELECT DISTINCT path, "
                              "bytes FROM capsules WHERE run_id=?) AS distinct_files",
                              (run_id,))[0][0])
    return stored


def violation_counts(db: Database, run_id: str | None = None) -> dict[tuple[str, str], int]:
    """{(run id, detector): count}, for one run or all."""
    where, args = ("WHERE run_id=?", (run_id,)) if run_id else ("", ())
    rows = db.rows(f"SELECT run_id, detector, COUNT(*) FROM violations {where} "
                   "GROUP BY run_id, detector", args)
    return {(r[0], r[1]): int(r[2]) for r in rows}


def violations(db: Database, run_id: str, since_id: int, detector: str | None,
               limit: int) -> list[dict[str, Any]]:
    sql = f"SELECT {', '.join(VIOLATION_COLS)} FROM violations WHERE run_id=? AND id>?"
    args: tuple[Any, ...] = (run_id, since_id)
    if detector is not None:
        sql, args = sql + " AND detector=?", (*args, detector)
    out = []
    for r in db.rows(sql + " ORDER BY id LIMIT ?", (*args, limit)):
        v = dict(zip(VIOLATION_COLS, r, strict=True))
        v["evidence"] = json.loads(v["evidence"])
        out.append(v)
    return out


def run_listing(db: Database) -> list[RunListing]:
    """Every run, oldest first, with its counts."""
    rows = db.rows(
        "SELECT r.id, r.env_id, r.frame, r.status, "
        "(SELECT COUNT(*) FROM checkpoints c WHERE c.run_id=r.id), "
        "(SELECT MIN(frame) FROM checkpoints c WHERE c.run_id=r.id), "
        "(SELECT COUNT(*) FROM violations v WHERE v.run_id=r.id), "
        "(SELECT COUNT(*) FROM restores s WHERE s.run_id=r.id) "
        "FROM runs r ORDER BY r.created")
    return [(r[0], r[1], int(r[2]), r[3], int(r[4]), r[5], int(r[6]), int(r[7])) for r in rows]


def run_ids(db: Database) -> set[str]:
    return {r[0] for r in db.rows("SELECT id FROM runs")}


def episode_seeds(db: Database, run_id: str) -> dict[int, tuple[int, int]]:
    """{episode: (first frame, env reset seed)} of the episodes the store can re-simulate."""
    return {int(e): (int(f), int(s)) for e, f, s in db.rows(
        "SELECT episode, first_frame, seed FROM episodes WHERE run_id=?", (run_id,))}


def restore_outcomes(db: Database, run_id: str) -> dict[int, tuple[str, int, int]]:
    """{restore id: (reason, frame after, frames discarded)}."""
    return {int(r[0]): (str(r[1]), int(r[2]), int(r[3])) for r in db.rows(
        "SELECT id, reason, frame_after, frames_discarded FROM restores WHERE run_id=?",
        (run_id,))}


def violation_marks(db: Database, run_id: str) -> list[tuple[int, str, str, int | None]]:
    """(frame, detector, action, restore id) of every stored violation."""
    return [(int(r[0]), str(r[1]), str(r[2]), r[3]) for r in db.rows(
        "SELECT frame, detector, action, restore_id FROM violations WHERE run_id=?",
        (run_id,))]
