"""Storage of one run: block, weight and checkpoint files plus their SQLite rows.

Durability protocol: files are written atomically first (their rows are *pending*); rows become
visible only in `commit`, one SQLite transaction per checkpoint. A crash at any moment leaves
the last committed state: files without rows are orphans, deleted on the next open; no row ever
names a partial file. Replaced and dropped files are unlinked only after the commit.
"""

from __future__ import annotations

import fcntl
import json
import os
import secrets
import shutil
import sqlite3
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from service.errors import Conflict, NotFound
from service.storage import capsules, codec, files
from service.storage.db import (
    DB_NAME,
    BlockRow,
    CheckpointRow,
    FileRow,
    WeightsRow,
    connect,
)

KINDS = ("blocks", "checkpoints", "weights")


@dataclass(frozen=True)
class Drop:
    """What a restore removes: checkpoints after a frame, blocks past a seq, some snapshots."""

    checkpoints_after: int
    blocks_past_seq: int
    weights: frozenset[int]
    # metrics and episodes (by first frame) from here on are dropped, violations marked
    # discarded
    history_from_frame: int


@dataclass
class Commit:
    frame: int
    pending_reseed: int | None
    metrics: Sequence[tuple[int, int, float, int, float]] = ()
    violations: Sequence[tuple[int, int, dict[str, Any], str]] = ()  # frame, episode, dict, act
    quarantine: Sequence[tuple[int, int, str, bytes]] = ()
    restore: dict[str, Any] | None = None
    drop: Drop | None = None
    restore_violation: int | None = None  # index into violations of the restore's cause
    # episodes begun: (episode id, first frame, env reset seed), what an audit re-simulates
    episodes: Sequence[tuple[int, int, int]] = ()
    ids: dict[str, Any] = field(default_factory=dict)


class Storage:
    def __init__(self, data_dir: Path, run_id: str, conn: sqlite3.Connection, lock: int) -> None:
        self.data_dir, self.run_id, self.conn, self._lock = data_dir, run_id, conn, lock
        self.root = data_dir / "runs" / run_id
        self.checkpoints: dict[int, CheckpointRow] = {}
        self.blocks: dict[int, BlockRow] = {}
        self.weights: dict[int, WeightsRow] = {}
        self._pending: list[tuple[str, Any]] = []
        # finished violation capsules, written by the next commit (service/storage/capsules.py)
        self.capsule_queue: list[Any] = []
        self._replaced: list[Path] = []
        self._unsynced_dirs: set[Path] = set()  # renames not yet durable: fsync before commit

    # --- lifecycle ------------------------------------------------------------------------

    @classmethod
    def create(cls, data_dir: Path, run_id: str, env_id: str, config_json: str) -> Storage:
        data_dir.mkdir(parents=True, exist_ok=True)
        conn = connect(data_dir / DB_NAME)
        root = data_dir / "runs" / run_id
        for kind in KINDS:
            (root / kind).mkdir(parents=True, exist_ok=True)
        conn.execute("INSERT INTO runs (id, env_id, created, config, status) VALUES (?,?,?,?,?)",
                     (run_id, env_id, time.time(), config_json, "open"))
        return cls(data_dir, run_id, conn, lock_run_dir(root))

    @classmethod
    def open(cls, data_dir: Path, run_id: str) -> tuple[Storage, str, int | None]:
        """(storage, config JSON, pending reseed) of an existing run; orphans are removed."""
        if not (data_dir / DB_NAME).exists():
            raise NotFound(f"no simguard data directory at {data_dir}")
        conn = connect(data_dir / DB_NAME)
        row = conn.execute("SELECT config, pending_reseed FROM runs WHERE id=?",
                           (run_id,)).fetchone()
        if row is None:
            conn.close()
            raise NotFound(f"run {run_id!r} not found in {data_dir}")
        st = cls(data_dir, run_id, conn, lock_run_dir(data_dir / "runs" / run_id))
        st._load_rows()
        st._remove_orphans()
        conn.execute("UPDATE runs SET status='open' WHERE id=?", (run_id,))
        return st, row[0], row[1]

    def set_config(self, config_json: str) -> None:
        """Replace the run's config before its first checkpoint (the guard resolved)."""
        if self.checkpoints:
            raise Conflict(f"run {self.run_id} has checkpoints: its config is fixed")
        self.conn.execute("UPDATE runs SET config=? WHERE id=?", (config_json, self.run_id))

    def change_config(self, config_json: str) -> None:
        """Replace the config of a run that has checkpoints (Run.change_guard: the guard's
        fields only); durable at once, the learning state does not depend on it."""
        self.conn.execute("UPDATE runs SET config=? WHERE id=?", (config_json, self.run_id))

    def discard(self) -> None:
        """Undo `create` after the run could not be built (e.g. an unknown env id)."""
        self.conn.execute("DELETE FROM runs WHERE id=?", (self.run_id,))
        self.conn.close()
        os.close(self._lock)
        shutil.rmtree(self.root, ignore_errors=True)

    def close(self) -> None:
        self.conn.execute("UPDATE runs SET status='closed' WHERE id=?", (self.run_id,))
        self.conn.close()
        os.close(self._lock)

    def _load_rows(self) -> None:
        q = self.conn.execute
        for r in q("SELECT frame, added, size, digest, path, sha256, bytes, reason FROM "
                   "checkpoints WHERE run_id=?", (self.run_id,)):
            self.checkpoints[r[0]] = CheckpointRow(r[0], r[1], r[2], r[3],
                                                   FileRow(r[4], r[5], r[6]), r[7])
        for r in q("SELECT idx, seq_lo, seq_hi, frame_lo, frame_hi, path, sha256, bytes FROM "
                   "blocks WHERE run_id=?", (self.run_id,)):
            self.blocks[r[0]] = BlockRow(r[0], r[1], r[2], r[3], r[4], FileRow(r[5], r[6], r[7]))
        for r in q("SELECT idx, path, sha256, bytes FROM weights WHERE run_id=?",
                   (self.run_id,)):
            self.weights[r[0]] = WeightsRow(r[0], FileRow(r[1], r[2], r[3]))

    def _remove_orphans(self) -> None:
        known = {c.file.path for c in self.checkpoints.values()}
        known |= {b.file.path for b in self.blocks.values()}
        known |= {w.file.path for w in self.weights.values()}
        for kind in KINDS:
            for p in (self.root / kind).iterdir():
                if f"{kind}/{p.name}" not in known:
                    p.unlink()
        capsules.remove_orphans(self)

    # --- writing files (rows pending until commit) ------------------------------------------

    def write_file(self, kind: str, stem: str, data: bytes) -> FileRow:
        """A file of another module's kind (capsules), its row to come with `add_pending`."""
        return self._write(kind, stem, data)

    def add_pending(self, kind: str, row: Any) -> None:
        self._pending.append((kind, row))

    def _write(self, kind: str, stem: str, data: bytes) -> FileRow:
        rel = f"{kind}/{stem}-{secrets.token_hex(4)}"
        sha = files.atomic_write(self.root / rel, data, sync_dir=False)
        self._unsynced_dirs.add(self.root / kind)
        return FileRow(rel, sha, len(data))

    def put_block(self, idx: int, arrays: codec.Arrays) -> BlockRow:
        frames = arrays["frame"]
        seq_lo = (idx - 1) * len(frames)  # block j (from 1, as in the paper): [(j-1)b, jb)
        f = self._write("blocks", f"b{idx:08d}", codec.encode_block(arrays))
        row = BlockRow(idx, seq_lo, seq_lo + len(frames), int(frames[0]), int(frames[-1]) + 1, f)
        self._replace(self.blocks.get(idx))
        self.blocks[idx] = row
        self._pending.append(("blocks", row))
        return row

    def put_weights(self, idx: int, tensors: dict[str, torch.Tensor]) -> WeightsRow:
        f = self._write("weights", f"w{idx:08d}", codec.encode_tensors(tensors, {"idx": idx}))
        row = WeightsRow(idx, f)
        self._replace(self.weights.get(idx))
        self.weights[idx] = row
        self._pending.append(("weights", row))
        return row

    def put_checkpoint(self, frame: int, added: int, size: int, digest: str,
                       tensors: dict[str, torch.Tensor], meta: dict[str, Any],
                       reason: str) -> CheckpointRow:
        f = self._write("checkpoints", f"c{frame:010d}", codec.encode_tensors(tensors, meta))
        row = CheckpointRow(frame, added, size, digest, f, reason)
        self._replace(self.checkpoints.get(frame))
        self.checkpoints[frame] = row
        self._pending.append(("checkpoints", row))
        return row

    def _replace(self, old: BlockRow | WeightsRow | CheckpointRow | None) -> None:
        if old is not None:
            self._pending = [(k, r) for k, r in self._pending if r is not old]
            self._replaced.append(self.root / old.file.path)

    # --- reading --------------------------------------------------------------------------

    def _read(self, f: FileRow) -> bytes:
        return files.read_verified(self.root / f.path, f.sha256, f.bytes)

    def read_block(self, idx: int) -> codec.Arrays:
        row = self.blocks[idx]
        return codec.decode_block(self._read(row.file), str(self.root / row.file.path))

    def read_weights(self, idx: int) -> dict[str, torch.Tensor]:
        row = self.weights[idx]
        return codec.decode_tensors(self._read(row.file), str(self.root / row.file.path))[0]

    def read_checkpoint(self, frame: int) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        row = self.checkpoints[frame]
        return codec.decode_tensors(self._read(row.file), str(self.root / row.file.path))

    def path_of(self, f: FileRow) -> Path:
        return self.root / f.path

    def total_bytes(self) -> int:
        rows: Iterable[Any] = [*self.checkpoints.values(), *self.blocks.values(),
                               *self.weights.values()]
        return sum(r.file.bytes for r in rows) + capsules.capsule_bytes(self.conn, self.run_id)

    def restore_count(self) -> int:
        """Committed restores of this run (a restore's exploration seed depends on it)."""
        return int(self.conn.execute("SELECT COUNT(*) FROM restores WHERE run_id=?",
                                     (self.run_id,)).fetchone()[0])

    def oldest_restorable_frame(self) -> int:
        return min(self.checkpoints)

    # --- the one transaction per checkpoint or restore --------------------------------------

    def commit(self, c: Commit) -> Commit:
        """Make pending rows, records and drops durable at once; fills c.ids."""
        capsules.write_queued(self)
        for d in self._unsynced_dirs:  # every pending file's rename is durable before its row
            files.fsync_dir(d)
        self._unsynced_dirs.clear()
        dropped = self._apply_drop_in_memory(c.drop) if c.drop else []
        run = self.run_id
        q = self.conn.execute
        q("BEGIN IMMEDIATE")
        try:
            if c.drop:
                self._drop_rows(c.drop)
            for kind, r in self._pending:
                if kind == "blocks":
                    q("INSERT OR REPLACE INTO blocks VALUES (?,?,?,?,?,?,?,?,?)",
                      (run, r.idx, r.seq_lo, r.seq_hi, r.frame_lo, r.frame_hi, *_f(r.file)))
                elif kind == capsules.KIND:
                    continue  # after the violations they show
                elif kind == "weights":
                    q("INSERT OR REPLACE INTO weights VALUES (?,?,?,?,?)",
                      (run, r.idx, *_f(r.file)))
                else:
                    q("INSERT OR REPLACE INTO checkpoints VALUES (?,?,?,?,?,?,?,?,?,?)",
                      (run, r.frame, r.added, r.size, r.digest, *_f(r.file), r.reason,
                       time.time()))
            c.ids["violations"] = [self._insert_violation(*v) for v in c.violations]
            unneeded = [self.root / r.file.path for kind, r in self._pending
                        if kind == capsules.KIND
                        and not capsules.insert_rows(self.conn, run, r)]
            q_ids = []
            if c.restore is not None and c.restore_violation is not None:
                c.ids["restore_violation"] = c.ids["violations"][c.restore_violation]
                c.restore["violation_id"] = c.ids["restore_violation"]
            if c.restore is not None:
                cur = q("INSERT INTO restores (run_id, created, " + ", ".join(c.restore)
                        + ") VALUES (?, ?" + ", ?" * len(c.restore) + ")",
                        (run, time.time(), *c.restore.values()))
                c.ids["restore"] = cur.lastrowid
                q("UPDATE violations SET restore_id=? WHERE run_id=? AND frame>=? "
                  "AND restore_id IS NULL",
                  (cur.lastrowid, run, c.restore["frame_after"]))
            for frame, episode, reason, data in c.quarantine:
                cur = q("INSERT INTO quarantine (run_id, frame, episode, reason, restore_id, "
                        "data) VALUES (?,?,?,?,?,?)",
                        (run, frame, episode, reason, c.ids.get("restore"), data))
                q_ids.append(cur.lastrowid)
            c.ids["quarantine"] = q_ids
            self.conn.executemany("INSERT INTO metrics VALUES (?,?,?,?,?,?)",
                                  [(run, *m) for m in c.metrics])
            self.conn.executemany("INSERT OR REPLACE INTO episodes VALUES (?,?,?,?)",
                                  [(run, *e) for e in c.episodes])
            q("UPDATE runs SET frame=?, pending_reseed=? WHERE id=?",
              (c.frame, c.pending_reseed, run))
            q("COMMIT")
        except BaseException:
            q("ROLLBACK")
            raise
        self._pending.clear()
        files.unlink_quietly([*self._replaced, *dropped, *unneeded])
        self._replaced.clear()
        return c

    def _insert_violation(self, frame: int, episode: int, v: dict[str, Any], action: str) -> int:
        cur = self.conn.execute(
            "INSERT INTO violations (run_id, frame, episode, detector, severity, message, "
            "evidence, action, created) VALUES (?,?,?,?,?,?,?,?,?)",
            (self.run_id, frame, episode, v["detector"], _severity(v["severity"]),
             v["message"], json.dumps(v["evidence"]), action, time.time()))
        return int(cur.lastrowid or 0)

    def _apply_drop_in_memory(self, d: Drop) -> list[Path]:
        gone: list[Any] = [c for f, c in self.checkpoints.items() if f > d.checkpoints_after]
        gone += [b for b in self.blocks.values() if b.seq_hi > d.blocks_past_seq]
        gone += [w for i, w in self.weights.items() if i in d.weights]
        ids = {id(r) for r in gone}
        self._pending = [(k, r) for k, r in self._pending if id(r) not in ids]
        self.checkpoints = {f: c for f, c in self.checkpoints.items()
                            if f <= d.checkpoints_after}
        self.blocks = {i: b for i, b in self.blocks.items() if b.seq_hi <= d.blocks_past_seq}
        self.weights = {i: w for i, w in self.weights.items() if i not in d.weights}
        return [self.root / r.file.path for r in gone]

    def _drop_rows(self, d: Drop) -> None:
        q, run = self.conn.execute, self.run_id
        q("DELETE FROM checkpoints WHERE run_id=? AND frame>?", (run, d.checkpoints_after))
        q("DELETE FROM blocks WHERE run_id=? AND seq_hi>?", (run, d.blocks_past_seq))
        q("DELETE FROM metrics WHERE run_id=? AND frame>=?", (run, d.history_from_frame))
        q("DELETE FROM episodes WHERE run_id=? AND first_frame>=?", (run, d.history_from_frame))
        for i in sorted(d.weights):
            q("DELETE FROM weights WHERE run_id=? AND idx=?", (run, i))


def _f(f: FileRow) -> tuple[str, str, int]:
    return f.path, f.sha256, f.bytes


def _severity(value: Any) -> float:
    return float(value) if not isinstance(value, str) else float("inf")


def lock_run_dir(root: Path) -> int:
    fd = os.open(root / "lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise Conflict(f"run directory {root} is open in another process") from None
    return fd
