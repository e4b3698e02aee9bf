"""Read-only queries on the Run store's SQLite (simguard.db) for the API: what `Run` offers
only on an open run (which its worker holds) or not at all (counts, sizes, filters). Opened
read-only, so the API can never change a run's durable state."""

from __future__ import annotations

import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

from service.errors import CapsuleNotFound
from service.history import read_restores
from service.restore.report import RestoreReport
from service.storage.capsules import CapsuleRow, capsule_row
from service.storage.db import DB_NAME

VIOLATION_COLS = ("id", "frame", "episode", "detector", "severity", "message", "evidence",
                  "action", "restore_id", "created")
CHECKPOINT_COLS = ("frame", "digest", "bytes", "reason", "created", "added", "size")


class StoreView:
    def __init__(self, data_dir: Path) -> None:
        self.path = data_dir / DB_NAME
        self._local = threading.local()

    def _conn(self) -> sqlite3.Connection | None:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            if not self.path.exists():
                return None  # no run was ever created here
            conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30.0)
            self._local.conn = conn
        return conn

    def _q(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        conn = self._conn()
        return [] if conn is None else conn.execute(sql, args).fetchall()

    def version(self) -> int | None:
        """Changes whenever another connection (a worker) commits to the store."""
        conn = self._conn()
        return None if conn is None else int(conn.execute("PRAGMA data_version").fetchone()[0])

    def run_row(self, run_id: str) -> tuple[str, str, int] | None:
        """(env_id, config JSON, durable frame)."""
        rows = self._q("SELECT env_id, config, frame FROM runs WHERE id=?", (run_id,))
        return (rows[0][0], rows[0][1], rows[0][2]) if rows else None

    def checkpoints(self, run_id: str) -> list[dict[str, Any]]:
        rows = self._q(f"SELECT {', '.join(CHECKPOINT_COLS)} FROM checkpoints WHERE run_id=? "
                       "ORDER BY frame", (run_id,))
        return [dict(zip(CHECKPOINT_COLS, r, strict=True)) for r in rows]

    def checkpoint_summary(self, run_id: str) -> tuple[int, int | None, int | None, str | None]:
        """(count, oldest frame, newest frame, newest digest)."""
        rows = self._q("SELECT COUNT(*), MIN(frame), MAX(frame) FROM checkpoints WHERE run_id=?",
                       (run_id,))
        count, lo, hi = rows[0] if rows else (0, None, None)
        digest = None
        if hi is not None:
            digest = self._q("SELECT digest FROM checkpoints WHERE run_id=? AND frame=?",
                             (run_id, hi))[0][0]
        return count, lo, hi, digest

    def storage_bytes(self, run_id: str) -> int:
        rows = self._q("SELECT (SELECT COALESCE(SUM(bytes), 0) FROM checkpoints WHERE run_id=?1)"
                       " + (SELECT COALESCE(SUM(bytes), 0) FROM blocks WHERE run_id=?1)"
                       " + (SELECT COALESCE(SUM(bytes), 0) FROM weights WHERE run_id=?1)",
                       (run_id,))
        stored = int(rows[0][0]) if rows else 0
        if self._has_capsules():
            stored += int(self._q("SELECT COALESCE(SUM(bytes), 0) FROM (SELECT DISTINCT path, "
                                  "bytes FROM capsules WHERE run_id=?)", (run_id,))[0][0])
        return stored

    def _has_capsules(self) -> bool:
        """Whether the store has the capsules table: a store no simguard with capsules has
        opened yet does not, and this read-only view cannot make it."""
        return bool(self._q("SELECT 1 FROM sqlite_master WHERE type='table' AND "
                            "name='capsules'"))

    def run_root(self, run_id: str) -> Path:
        return self.path.parent / "runs" / run_id

    def capsule(self, run_id: str, violation_id: int) -> CapsuleRow:
        conn = self._conn()
        if conn is None or not self._has_capsules():
            raise CapsuleNotFound(run_id, violation_id, "no capsule was ever stored here")
        return capsule_row(conn, run_id, violation_id)

    def violation_counts(self, run_id: str | None = None) -> dict[tuple[str, str], int]:
        """{(run id, detector): count}, for one run or all."""
        where, args = ("WHERE run_id=?", (run_id,)) if run_id else ("", ())
        rows = self._q(f"SELECT run_id, detector, COUNT(*) FROM violations {where} "
                       "GROUP BY run_id, detector", args)
        return {(r[0], r[1]): r[2] for r in rows}

    def violations(self, run_id: str, since_id: int, detector: str | None,
                   limit: int) -> list[dict[str, Any]]:
        sql = f"SELECT {', '.join(VIOLATION_COLS)} FROM violations WHERE run_id=? AND id>?"
        args: tuple[Any, ...] = (run_id, since_id)
        if detector is not None:
            sql, args = sql + " AND detector=?", (*args, detector)
        rows = self._q(sql + " ORDER BY id LIMIT ?", (*args, limit))
        out = []
        for r in rows:
            v = dict(zip(VIOLATION_COLS, r, strict=True))
            v["evidence"] = json.loads(v["evidence"])
            out.append(v)
        return out

    def restore_counts(self) -> dict[str, int]:
        return {r[0]: r[1] for r in self._q("SELECT run_id, COUNT(*) FROM restores "
                                             "GROUP BY run_id")}

    def restore_count(self, run_id: str) -> int:
        rows = self._q("SELECT COUNT(*) FROM restores WHERE run_id=?", (run_id,))
        return int(rows[0][0]) if rows else 0

    def restores(self, run_id: str) -> list[RestoreReport]:
        conn = self._conn()
        return [] if conn is None else read_restores(conn, run_id)
