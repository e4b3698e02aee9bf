"""Where a run's blobs (blocks, weight snapshots, checkpoints, capsules) live: crash-safe files
under the run's directory (embedded store) or rows of PostgreSQL's `blobs` table (cluster
store). Each is named by the relative path its row records (`blocks/b00000001-1a2b3c4d`) and
read back only against the row's SHA-256 and size (CorruptFile otherwise).

A blob is *staged* first: a file is written (atomically) at once, PostgreSQL's bytes wait in
memory; either way it is durable only with the commit that makes its row visible (files:
their renames are fsynced before the row's transaction; PostgreSQL: inserted in it)."""

from __future__ import annotations

import hashlib
import secrets
import shutil
from pathlib import Path
from typing import Protocol

from service.errors import CorruptFile
from service.storage import files
from service.storage.db import FileRow
from service.storage.sql import Database

KINDS = ("blocks", "checkpoints", "weights")
CAPSULES = "capsules"


class BlobStore(Protocol):
    def create(self) -> None: ...

    def stage(self, kind: str, stem: str, data: bytes) -> FileRow: ...

    def before_commit(self) -> None:
        """Before the row transaction: what the staged blobs need to be durable."""
        ...

    def commit_staged(self, db: Database, skip: set[str]) -> None:
        """Inside the row transaction: the staged blobs, but those in `skip`."""
        ...

    def committed(self) -> None:
        """After the row transaction that `commit_staged` was part of committed."""
        ...

    def drop(self, db: Database, paths: list[str]) -> None:
        """Inside a row transaction whose rows no longer name `paths`."""
        ...

    def dropped(self, paths: list[str]) -> None:
        """After that transaction committed."""
        ...

    def read(self, f: FileRow) -> bytes: ...

    def name(self, path: str) -> str:
        """How messages (CorruptFile) name the blob at `path`."""
        ...

    def remove_orphans(self, known: set[str]) -> None:
        """Blobs no committed row names (a crash between staging and commit)."""
        ...

    def destroy(self) -> None: ...


def new_path(kind: str, stem: str) -> str:
    return f"{kind}/{stem}-{secrets.token_hex(4)}"


class FileBlobs:
    """The embedded store's files under data_dir/runs/<id>/."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._unsynced_dirs: set[Path] = set()  # renames not yet durable: fsync before commit

    def create(self) -> None:
        for kind in KINDS:
            (self.root / kind).mkdir(parents=True, exist_ok=True)

    def stage(self, kind: str, stem: str, data: bytes) -> FileRow:
        rel = new_path(kind, stem)
        (self.root / kind).mkdir(exist_ok=True)  # runs stored before capsules have none
        sha = files.atomic_write(self.root / rel, data, sync_dir=False)
        self._unsynced_dirs.add(self.root / kind)
        return FileRow(rel, sha, len(data))

    def before_commit(self) -> None:
        for d in self._unsynced_dirs:  # every pending file's rename is durable before its row
            files.fsync_dir(d)
        self._unsynced_dirs.clear()

    def commit_staged(self, db: Database, skip: set[str]) -> None:
        pass  # on disk already

    def committed(self) -> None:
        pass

    def drop(self, db: Database, paths: list[str]) -> None:
        pass  # unlinked only once no committed row names them

    def dropped(self, paths: list[str]) -> None:
        files.unlink_quietly([self.root / p for p in paths])

    def read(self, f: FileRow) -> bytes:
        return files.read_verified(self.root / f.path, f.sha256, f.bytes)

    def name(self, path: str) -> str:
        return str(self.root / path)

    def path(self, f: FileRow) -> Path:
        return self.root / f.path

    def remove_orphans(self, known: set[str]) -> None:
        for kind in (*KINDS, CAPSULES):
            folder = self.root / kind
            if folder.is_dir():
                files.unlink_quietly([p for p in folder.iterdir()
                                      if f"{kind}/{p.name}" not in known])

    def destroy(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


class PostgresBlobs:
    """The cluster store's `blobs` rows (bytea), written in the commit that names them."""

    def __init__(self, db: Database, run_id: str, where: str) -> None:
        self.db, self.run_id, self.where = db, run_id, where
        self._staged: dict[str, bytes] = {}

    def create(self) -> None:
        pass

    def stage(self, kind: str, stem: str, data: bytes) -> FileRow:
        rel = new_path(kind, stem)
        self._staged[rel] = data
        return FileRow(rel, hashlib.sha256(data).hexdigest(), len(data))

    def before_commit(self) -> None:
        pass

    def commit_staged(self, db: Database, skip: set[str]) -> None:
        db.many("INSERT INTO blobs (run_id, path, data) VALUES (?, ?, ?)",
                [(self.run_id, p, d) for p, d in self._staged.items() if p not in skip])

    def committed(self) -> None:
        self._staged.clear()  # kept until here: a rolled-back commit can be tried again

    def drop(self, db: Database, paths: list[str]) -> None:
        for p in paths:
            self._staged.pop(p, None)
        db.many("DELETE FROM blobs WHERE run_id=? AND path=?", [(self.run_id, p) for p in paths])

    def dropped(self, paths: list[str]) -> None:
        pass  # gone with their rows

    def read(self, f: FileRow) -> bytes:
        name = self.name(f.path)
        data = self._staged.get(f.path)
        if data is None:
            found = self.db.rows("SELECT data FROM blobs WHERE run_id=? AND path=?",
                                 (self.run_id, f.path))
            if not found:
                raise CorruptFile(name, "missing")
            data = bytes(found[0][0])
        if len(data) != f.bytes:
            raise CorruptFile(name, f"truncated or resized: {len(data)} bytes, expected "
                                    f"{f.bytes}")
        if hashlib.sha256(data).hexdigest() != f.sha256:
            raise CorruptFile(name, "contents do not match the recorded SHA-256")
        return data

    def name(self, path: str) -> str:
        return f"{self.where} blobs/{self.run_id}/{path}"

    def remove_orphans(self, known: set[str]) -> None:
        pass  # a blob is committed with its row or not at all

    def destroy(self) -> None:
        self.db.run("DELETE FROM blobs WHERE run_id=?", (self.run_id,))
