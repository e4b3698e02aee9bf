"""Storage of one run: its block, weight and checkpoint blobs plus their rows, in the embedded
store (SQLite WAL, files under the run's directory) or the cluster store (PostgreSQL rows and
bytea blobs); service/storage/location.py says which.

Durability protocol: blobs are staged first (their rows are *pending*); rows become visible
only in `commit`, one transaction per checkpoint. A crash at any moment leaves the last
committed state: no row ever names a partial blob. Files are written atomically before the
transaction and those without rows (orphans) are deleted on the next open; replaced and dropped
files are unlinked only after the commit. PostgreSQL's blobs are inserted and deleted in the
commit's own transaction.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from service.errors import Conflict, NotFound
from service.history import StoredViolation
from service.restore.report import RestoreReport
from service.storage import capsules, codec, queries
from service.storage.blobs import BlobStore, FileBlobs, PostgresBlobs
from service.storage.db import BlockRow, CheckpointRow, FileRow, WeightsRow
from service.storage.location import StoreLocation, as_location
from service.storage.sql import Database, upsert

BLOCK_COLS = ("run_id", "idx", "seq_lo", "seq_hi", "frame_lo", "frame_hi", "path", "sha256",
              "bytes")
WEIGHT_COLS = ("run_id", "idx", "path", "sha256", "bytes")
CHECKPOINT_COLS = ("run_id", "frame", "added", "size", "digest", "path", "sha256", "bytes",
                   "reason", "created")
UPSERT_BLOCK = upsert("blocks", BLOCK_COLS, ("run_id", "idx"))
UPSERT_WEIGHTS = upsert("weights", WEIGHT_COLS, ("run_id", "idx"))
UPSERT_CHECKPOINT = upsert("checkpoints", CHECKPOINT_COLS, ("run_id", "frame"))
UPSERT_EPISODE = upsert("episodes", ("run_id", "episode", "first_frame", "seed"),
                        ("run_id", "episode"))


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
    def __init__(self, where: StoreLocation, run_id: str, db: Database, blobs: BlobStore,
                 release: Callable[[], None]) -> None:
        self.where, self.run_id, self.db, self.blobs = where, run_id, db, blobs
        self._release = release
        self.data_dir = where.data_dir
        # the embedded store's directory of the run (the cluster store writes none)
        self.root = where.run_dir(run_id)
        self.checkpoints: dict[int, CheckpointRow] = {}
        self.blocks: dict[int, BlockRow] = {}
        self.weights: dict[int, WeightsRow] = {}
        self._pending: list[tuple[str, Any]] = []
        # finished violation capsules, written by the next commit (service/storage/capsules.py)
        self.capsule_queue: list[Any] = []
        self._replaced: list[str] = []  # paths of blobs whose rows the next commit replaces

    # --- lifecycle ------------------------------------------------------------------------

    @classmethod
    def _locked(cls, where: StoreLocation, run_id: str, db: Database) -> Storage:
        """The run's storage, holding the run's lock (Conflict when another process has it)."""
        if where.database is not None:
            from service.storage.postgres import PostgresDatabase, lock_run, run_lock_key

            assert isinstance(db, PostgresDatabase)
            lock_run(db, run_id)  # a process that dies releases it with its connection
            return cls(where, run_id, db, PostgresBlobs(db, run_id, where.describe()),
                       lambda: db.unlock(run_lock_key(run_id)))
        fd = lock_run_dir(where.run_dir(run_id))
        return cls(where, run_id, db, FileBlobs(where.run_dir(run_id)), lambda: os.close(fd))

    @classmethod
    def create(cls, where: StoreLocation | str | Path, run_id: str, env_id: str,
               config_json: str) -> Storage:
        where = as_location(where)
        db = where.store_rows()
        try:
            if where.database is None:
                FileBlobs(where.run_dir(run_id)).create()
            db.run("INSERT INTO runs (id, env_id, created, config, status) VALUES (?,?,?,?,?)",
                   (run_id, env_id, time.time(), config_json, "open"))
            return cls._locked(where, run_id, db)
        except BaseException:
            db.close()
            raise

    @classmethod
    def open(cls, where: StoreLocation | str | Path,
             run_id: str) -> tuple[Storage, str, int | None]:
        """(storage, config JSON, pending reseed) of an existing run; orphans are removed."""
        where = as_location(where)
        if not where.store_exists():
            raise NotFound(f"no simguard data directory at {where.data_dir}")
        db = where.store_rows()
        try:
            row = db.rows("SELECT config, pending_reseed FROM runs WHERE id=?", (run_id,))
            if not row:
                raise NotFound(f"run {run_id!r} not found in {where.describe()}")
            st = cls._locked(where, run_id, db)
        except BaseException:
            db.close()
            raise
        st._load_rows()
        st._remove_orphans()
        db.run("UPDATE runs SET status='open' WHERE id=?", (run_id,))
        return st, row[0][0], row[0][1]

    def set_config(self, config_json: str) -> None:
        """Replace the run's config before its first checkpoint (the guard resolved)."""
        if self.checkpoints:
            raise Conflict(f"run {self.run_id} has checkpoints: its config is fixed")
        self.db.run("UPDATE runs SET config=? WHERE id=?", (config_json, self.run_id))

    def change_config(self, config_json: str) -> None:
        """Replace the config of a run that has checkpoints (Run.change_guard: the guard's
        fields only); durable at once, the learning state does not depend on it."""
        self.db.run("UPDATE runs SET config=? WHERE id=?", (config_json, self.run_id))

    def discard(self) -> None:
        """Undo `create` after the run could not be built (e.g. an unknown env id)."""
        self.db.run("DELETE FROM runs WHERE id=?", (self.run_id,))
        self.blobs.destroy()
        self._release()
        self.db.close()

    def close(self) -> None:
        self.db.run("UPDATE runs SET status='closed' WHERE id=?", (self.run_id,))
        # released before the connection closes: PostgreSQL frees a closed session's locks
        # only once its backend has exited, which a reopen right after must not race
        self._release()
        self.db.close()

    def _load_rows(self) -> None:
        q, run = self.db.rows, (self.run_id,)
        for r in q("SELECT frame, added, size, digest, path, sha256, bytes, reason FROM "
                   "checkpoints WHERE run_id=?", run):
            self.checkpoints[r[0]] = CheckpointRow(r[0], r[1], r[2], r[3],
                                                   FileRow(r[4], r[5], r[6]), r[7])
        for r in q("SELECT idx, seq_lo, seq_hi, frame_lo, frame_hi, path, sha256, bytes FROM "
                   "blocks WHERE run_id=?", run):
            self.blocks[r[0]] = BlockRow(r[0], r[1], r[2], r[3], r[4], FileRow(r[5], r[6], r[7]))
        for r in q("SELECT idx, path, sha256, bytes FROM weights WHERE run_id=?", run):
            self.weights[r[0]] = WeightsRow(r[0], FileRow(r[1], r[2], r[3]))

    def _remove_orphans(self) -> None:
        known = {c.file.path for c in self.checkpoints.values()}
        known |= {b.file.path for b in self.blocks.values()}
        known |= {w.file.path for w in self.weights.values()}
        known |= capsules.capsule_paths(self.db, self.run_id)
        self.blobs.remove_orphans(known)

    @contextlib.contextmanager
    def forgetting(self, paths: list[str]) -> Iterator[Database]:
        """A row transaction after which the blobs at `paths`, which its rows stop naming,
        are gone (with it in PostgreSQL, right after it on disk)."""
        with self.db.transaction():
            yield self.db
            self.blobs.drop(self.db, paths)
        self.blobs.dropped(paths)

    # --- writing blobs (rows pending until commit) ------------------------------------------

    def write_file(self, kind: str, stem: str, data: bytes) -> FileRow:
        """A blob of another module's kind (capsules), its row to come with `add_pending`."""
        return self.blobs.stage(kind, stem, data)

    def add_pending(self, kind: str, row: Any) -> None:
        self._pending.append((kind, row))

    def put_block(self, idx: int, arrays: codec.Arrays) -> BlockRow:
        frames = arrays["frame"]
        seq_lo = (idx - 1) * len(frames)  # block j (from 1, as in the paper): [(j-1)b, jb)
        f = self.blobs.stage("blocks", f"b{idx:08d}", codec.encode_block(arrays))
        row = BlockRow(idx, seq_lo, seq_lo + len(frames), int(frames[0]), int(frames[-1]) + 1, f)
        self._replace(self.blocks.get(idx))
        self.blocks[idx] = row
        self._pending.append(("blocks", row))
        return row

    def put_weights(self, idx: int, tensors: dict[str, torch.Tensor]) -> WeightsRow:
        f = self.blobs.stage("weights", f"w{idx:08d}",
                             codec.encode_tensors(tensors, {"idx": idx}))
        row = WeightsRow(idx, f)
        self._replace(self.weights.get(idx))
        self.weights[idx] = row
        self._pending.append(("weights", row))
        return row

    def put_checkpoint(self, frame: int, added: int, size: int, digest: str,
                       tensors: dict[str, torch.Tensor], meta: dict[str, Any],
                       reason: str) -> CheckpointRow:
        f = self.blobs.stage("checkpoints", f"c{frame:010d}",
                             codec.encode_tensors(tensors, meta))
        row = CheckpointRow(frame, added, size, digest, f, reason)
        self._replace(self.checkpoints.get(frame))
        self.checkpoints[frame] = row
        self._pending.append(("checkpoints", row))
        return row

    def _replace(self, old: BlockRow | WeightsRow | CheckpointRow | None) -> None:
        if old is not None:
            self._pending = [(k, r) for k, r in self._pending if r is not old]
            self._replaced.append(old.file.path)

    # --- reading --------------------------------------------------------------------------

    def read_blob(self, f: FileRow) -> bytes:
        """The blob's bytes, verified against its row (CorruptFile naming it otherwise)."""
        return self.blobs.read(f)

    def name_of(self, f: FileRow | str) -> str:
        """How messages name a blob (or a kind of blob: "blocks")."""
        return self.blobs.name(f if isinstance(f, str) else f.path)

    def read_block(self, idx: int) -> codec.Arrays:
        row = self.blocks[idx]
        return codec.decode_block(self.read_blob(row.file), self.name_of(row.file))

    def read_weights(self, idx: int) -> dict[str, torch.Tensor]:
        row = self.weights[idx]
        return codec.decode_tensors(self.read_blob(row.file), self.name_of(row.file))[0]

    def read_checkpoint(self, frame: int) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        row = self.checkpoints[frame]
        return codec.decode_tensors(self.read_blob(row.file), self.name_of(row.file))

    def path_of(self, f: FileRow) -> Path:
        """The embedded store's file of a blob."""
        return self.root / f.path

    def total_bytes(self) -> int:
        rows: Iterable[Any] = [*self.checkpoints.values(), *self.blocks.values(),
                               *self.weights.values()]
        return sum(r.file.bytes for r in rows) + capsules.capsule_bytes(self.db, self.run_id)

    def restore_count(self) -> int:
        """Committed restores of this run (a restore's exploration seed depends on it)."""
        return queries.restore_count(self.db, self.run_id)

    def oldest_restorable_frame(self) -> int:
        return min(self.checkpoints)

    def violations(self) -> list[StoredViolation]:
        return queries.read_violations(self.db, self.run_id)

    def restores(self) -> list[RestoreReport]:
        return queries.read_restores(self.db, self.run_id)

    # --- the one transaction per checkpoint or restore --------------------------------------

    def commit(self, c: Commit) -> Commit:
        """Make pending rows, records and drops durable at once; fills c.ids."""
        capsules.write_queued(self)
        self.blobs.before_commit()
        gone = [*self._replaced, *(self._apply_drop_in_memory(c.drop) if c.drop else [])]
        run, db = self.run_id, self.db
        with db.transaction():
            if c.drop:
                self._drop_rows(c.drop)
            for kind, r in self._pending:
                if kind == "blocks":
                    db.run(UPSERT_BLOCK, (run, r.idx, r.seq_lo, r.seq_hi, r.frame_lo,
                                          r.frame_hi, *_f(r.file)))
                elif kind == capsules.KIND:
                    continue  # after the violations they show
                elif kind == "weights":
                    db.run(UPSERT_WEIGHTS, (run, r.idx, *_f(r.file)))
                else:
                    db.run(UPSERT_CHECKPOINT, (run, r.frame, r.added, r.size, r.digest,
                                               *_f(r.file), r.reason, time.time()))
            c.ids["violations"] = [self._insert_violation(*v) for v in c.violations]
            gone += [r.file.path for kind, r in self._pending
                     if kind == capsules.KIND and not capsules.insert_rows(db, run, r)]
            if c.restore is not None and c.restore_violation is not None:
                c.ids["restore_violation"] = c.ids["violations"][c.restore_violation]
                c.restore["violation_id"] = c.ids["restore_violation"]
            if c.restore is not None:
                restore_id = db.insert("restores", {"run_id": run, "created": time.time(),
                                                    **c.restore})
                c.ids["restore"] = restore_id
                db.run("UPDATE violations SET restore_id=? WHERE run_id=? AND frame>=? "
                       "AND restore_id IS NULL", (restore_id, run, c.restore["frame_after"]))
            c.ids["quarantine"] = [
                db.insert("quarantine", {"run_id": run, "frame": frame, "episode": episode,
                                         "reason": reason, "restore_id": c.ids.get("restore"),
                                         "data": data})
                for frame, episode, reason, data in c.quarantine]
            db.many("INSERT INTO metrics (run_id, frame, episode, episode_return, length, "
                    "epsilon) VALUES (?,?,?,?,?,?)", [(run, *m) for m in c.metrics])
            db.many(UPSERT_EPISODE, [(run, *e) for e in c.episodes])
            db.run("UPDATE runs SET frame=?, pending_reseed=? WHERE id=?",
                   (c.frame, c.pending_reseed, run))
            self.blobs.commit_staged(db, set(gone))
            self.blobs.drop(db, gone)
        self.blobs.committed()
        self._pending.clear()
        self.blobs.dropped(gone)
        self._replaced.clear()
        return c

    def _insert_violation(self, frame: int, episode: int, v: dict[str, Any], action: str) -> int:
        return self.db.insert("violations", {
            "run_id": self.run_id, "frame": frame, "episode": episode,
            "detector": v["detector"], "severity": _severity(v["severity"]),
            "message": v["message"], "evidence": json.dumps(v["evidence"]), "action": action,
            "created": time.time()})

    def _apply_drop_in_memory(self, d: Drop) -> list[str]:
        gone: list[Any] = [c for f, c in self.checkpoints.items() if f > d.checkpoints_after]
        gone += [b for b in self.blocks.values() if b.seq_hi > d.blocks_past_seq]
        gone += [w for i, w in self.weights.items() if i in d.weights]
        ids = {id(r) for r in gone}
        self._pending = [(k, r) for k, r in self._pending if id(r) not in ids]
        self.checkpoints = {f: c for f, c in self.checkpoints.items()
                            if f <= d.checkpoints_after}
        self.blocks = {i: b for i, b in self.blocks.items() if b.seq_hi <= d.blocks_past_seq}
        self.weights = {i: w for i, w in self.weights.items() if i not in d.weights}
        return [r.file.path for r in gone]

    def _drop_rows(self, d: Drop) -> None:
        q, run = self.db.run, self.run_id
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
