"""Read-only views of the Run store for the API: what `Run` offers only on an open run (which
its worker holds) or not at all (counts, sizes, filters, capsule blobs). Its connections are
read-only, so the API can never change a run's durable state; the queries are
service/storage/queries.py's."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, TypeVar

from service.errors import CapsuleNotFound
from service.restore.report import RestoreReport
from service.storage import queries
from service.storage.blobs import BlobStore, FileBlobs, PostgresBlobs
from service.storage.capsules import CapsuleRow, capsule_row
from service.storage.location import StoreLocation
from service.storage.sql import Database

T = TypeVar("T")


class StoreView:
    """One read-only connection per API thread."""

    def __init__(self, where: StoreLocation) -> None:
        self.where = where
        self._local = threading.local()

    def _db(self) -> Database | None:
        db = getattr(self._local, "db", None)
        if db is None:
            if not self.where.store_exists():
                return None  # no run was ever created here
            db = self.where.store_rows(read_only=True)
            self._local.db = db
        return db

    def _q(self, query: Callable[..., T], empty: T, *args: Any) -> T:
        db = self._db()
        return empty if db is None else query(db, *args)

    def version(self) -> int | None:
        """Changes whenever another connection (a worker) commits to the store."""
        db = self._db()
        return None if db is None else db.version()

    def run_row(self, run_id: str) -> tuple[str, str, int] | None:
        """(env_id, config JSON, durable frame)."""
        return self._q(queries.run_row, None, run_id)

    def checkpoints(self, run_id: str) -> list[dict[str, Any]]:
        return self._q(queries.checkpoints, [], run_id)

    def checkpoint_summary(self, run_id: str) -> tuple[int, int | None, int | None, str | None]:
        """(count, oldest frame, newest frame, newest digest)."""
        return self._q(queries.checkpoint_summary, (0, None, None, None), run_id)

    def storage_bytes(self, run_id: str) -> int:
        return self._q(queries.storage_bytes, 0, run_id)

    def capsule(self, run_id: str, violation_id: int) -> CapsuleRow:
        db = self._db()
        if db is None or not db.has_table("capsules"):
            raise CapsuleNotFound(run_id, violation_id, "no capsule was ever stored here")
        return capsule_row(db, run_id, violation_id)

    def _blobs(self, run_id: str) -> BlobStore:
        db = self._db()
        if self.where.clustered and db is not None:
            return PostgresBlobs(db, run_id, self.where.describe())
        return FileBlobs(self.where.run_dir(run_id))

    def capsule_bytes(self, run_id: str, row: CapsuleRow) -> bytes:
        """The capsule's blob, verified against its row (CorruptFile naming it)."""
        return self._blobs(run_id).read(row.file)

    def capsule_file(self, run_id: str, row: CapsuleRow) -> Any:
        """The decoded capsule (detectors.capsule.Capsule)."""
        from service.storage.capsule_file import decode_capsule  # mujoco: on demand

        return decode_capsule(self.capsule_bytes(run_id, row),
                              self._blobs(run_id).name(row.file.path))

    def violation_counts(self, run_id: str | None = None) -> dict[tuple[str, str], int]:
        """{(run id, detector): count}, for one run or all."""
        return self._q(queries.violation_counts, {}, run_id)

    def violations(self, run_id: str, since_id: int, detector: str | None,
                   limit: int) -> list[dict[str, Any]]:
        return self._q(queries.violations, [], run_id, since_id, detector, limit)

    def restore_counts(self) -> dict[str, int]:
        return self._q(queries.restore_counts, {})

    def restore_count(self, run_id: str) -> int:
        return self._q(queries.restore_count, 0, run_id)

    def restores(self, run_id: str) -> list[RestoreReport]:
        return self._q(queries.read_restores, [], run_id)
