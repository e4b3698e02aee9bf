"""A connection to a store's rows, whichever database holds them. SQL is written once, in the
dialect both SQLite (3.24+) and PostgreSQL read: `?` parameters (PostgreSQL's connection turns
them into `%s`), `INSERT ... ON CONFLICT (...) DO UPDATE` for upserts, no RETURNING (`insert`
returns the new id). Only service/storage writes SQL; the rest of the service calls it."""

from __future__ import annotations

import contextlib
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

Row = tuple[Any, ...]


class Database(Protocol):
    """One connection; not shared between threads unless its owner serialises the calls."""

    dialect: str  # "sqlite" or "postgresql"

    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[Row]: ...

    def run(self, sql: str, args: Sequence[Any] = ()) -> None: ...

    def many(self, sql: str, rows: Iterable[Sequence[Any]]) -> None: ...

    def insert(self, table: str, values: dict[str, Any]) -> int:
        """Insert one row into a table with an `id` column; the new id."""
        ...

    def transaction(self) -> contextlib.AbstractContextManager[None]:
        """All statements inside commit together or not at all (and the caller's exception
        propagates)."""
        ...

    def version(self) -> int:
        """Changes whenever any connection commits to the database."""
        ...

    def has_table(self, name: str) -> bool: ...

    def close(self) -> None: ...


def upsert(table: str, columns: Sequence[str], key: Sequence[str]) -> str:
    """INSERT of every column that replaces the row with the same key."""
    update = ", ".join(f"{c}=excluded.{c}" for c in columns if c not in key)
    return (f"INSERT INTO {table} ({', '.join(columns)}) VALUES "
            f"({', '.join('?' * len(columns))}) ON CONFLICT ({', '.join(key)}) DO UPDATE SET "
            f"{update}")


class SqliteDatabase:
    """SQLite in WAL mode, autocommit outside `transaction` (BEGIN IMMEDIATE: one writer)."""

    dialect = "sqlite"

    def __init__(self, path: Path, ddl: str | None, read_only: bool = False,
                 synchronous: str = "FULL", shared: bool = False) -> None:
        self.path = path
        if read_only:
            self.conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30.0,
                                        check_same_thread=not shared)
            return
        self.conn = sqlite3.connect(path, isolation_level=None, timeout=30.0,
                                    check_same_thread=not shared)
        self.conn.execute("PRAGMA journal_mode=WAL")
        # FULL: a commit that returned is on disk (the Run store commits once per block);
        # the daemon's records take NORMAL (see service/daemon/registry.py).
        self.conn.execute(f"PRAGMA synchronous={synchronous}")
        self.conn.execute("PRAGMA foreign_keys=ON")
        if ddl:
            self.conn.executescript(ddl)

    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[Row]:
        return self.conn.execute(sql, tuple(args)).fetchall()

    def run(self, sql: str, args: Sequence[Any] = ()) -> None:
        self.conn.execute(sql, tuple(args))

    def many(self, sql: str, rows: Iterable[Sequence[Any]]) -> None:
        self.conn.executemany(sql, (tuple(r) for r in rows))

    def insert(self, table: str, values: dict[str, Any]) -> int:
        cur = self.conn.execute(f"INSERT INTO {table} ({', '.join(values)}) VALUES "
                                f"({', '.join('?' * len(values))})", tuple(values.values()))
        return int(cur.lastrowid or 0)

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    def version(self) -> int:
        return int(self.conn.execute("PRAGMA data_version").fetchone()[0])

    def has_table(self, name: str) -> bool:
        return bool(self.rows("SELECT 1 FROM sqlite_master WHERE type='table' AND name=?",
                              (name,)))

    def close(self) -> None:
        self.conn.close()
