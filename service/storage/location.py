"""Where a store keeps its rows and blobs: the embedded store (SQLite files and run
directories in the data directory, the default) or the cluster store (PostgreSQL, named by a
postgresql:// URL). The one object the rest of the service passes around to reach a store;
picklable, so a worker process gets it as it is."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from service.storage.db import DB_NAME
from service.storage.sql import Database, SqliteDatabase

DAEMON_DB_NAME = "daemon.db"


@dataclass(frozen=True)
class StoreLocation:
    data_dir: Path
    database: str | None = None  # postgresql://...; None: embedded in data_dir

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", Path(self.data_dir))
        if self.database == "":
            object.__setattr__(self, "database", None)

    @property
    def clustered(self) -> bool:
        return self.database is not None

    def describe(self) -> str:
        """The store as messages name it (never a password)."""
        if self.database is None:
            return str(self.data_dir)
        from service.storage.postgres import redact

        return redact(self.database)

    def store_exists(self) -> bool:
        """Whether a run was ever stored here (the embedded store's file is made on first use;
        a PostgreSQL database holds the schema from its first connection)."""
        return self.clustered or (self.data_dir / DB_NAME).exists()

    def daemon_exists(self) -> bool:
        return self.clustered or (self.data_dir / DAEMON_DB_NAME).exists()

    def store_rows(self, read_only: bool = False) -> Database:
        """A connection to the Run store's rows (created if need be, unless read-only)."""
        if self.database is not None:
            from service.storage.postgres import PostgresDatabase

            return PostgresDatabase(self.database, read_only=read_only)
        from service.storage.sqlite_ddl import STORE_DDL

        if not read_only:
            self.data_dir.mkdir(parents=True, exist_ok=True)
        return SqliteDatabase(self.data_dir / DB_NAME, None if read_only else STORE_DDL,
                              read_only=read_only)

    def daemon_rows(self, read_only: bool = False) -> Database:
        """A connection to the daemon's records, usable from any thread (its owner
        serialises the calls)."""
        if self.database is not None:
            from service.storage.postgres import PostgresDatabase

            return PostgresDatabase(self.database, read_only=read_only)
        from service.storage.sqlite_ddl import DAEMON_DDL

        if not read_only:
            self.data_dir.mkdir(parents=True, exist_ok=True)
        # No fsync per status write (the daemon's lock would be held through it and stall API
        # reads); WAL keeps the file consistent, an OS crash may lose the last reports. What
        # must survive (checkpoints) lives in the Run store, which syncs every commit.
        return SqliteDatabase(self.data_dir / DAEMON_DB_NAME,
                              None if read_only else DAEMON_DDL, read_only=read_only,
                              synchronous="NORMAL", shared=True)

    def run_dir(self, run_id: str) -> Path:
        """The embedded store's directory of a run (its files and lock)."""
        return self.data_dir / "runs" / run_id


def as_location(where: StoreLocation | str | Path) -> StoreLocation:
    """A data directory alone is the embedded store in it."""
    return where if isinstance(where, StoreLocation) else StoreLocation(Path(where))
