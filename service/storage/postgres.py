"""PostgreSQL for the cluster store (psycopg 3, the `cluster` extra): the connection behind
`Database`, the schema brought to alembic's head revision, and the advisory locks that stand
for the embedded store's fcntl locks (a session's locks go with it when its process dies)."""

from __future__ import annotations

import contextlib
import hashlib
import time
import zlib
from collections.abc import Iterable, Iterator, Sequence
from functools import lru_cache
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from service.errors import Conflict, InvalidValue
from service.storage.sql import Row

# the newest revision in service/storage/migrations/versions (a test checks they agree)
HEAD_REVISION = "0001"
MIGRATION_LOCK = 0x53494D47  # "SIMG": one migrator at a time
# A killed holder's lock is freed only once its backend has seen the connection drop and
# exited (milliseconds, more on a loaded machine); a taker waits this long before it reports
# the lock held, as the kernel frees a dead process's flock at once.
LOCK_GRACE_S = 2.0


def redact(url: str) -> str:
    """The URL without its password, for messages and logs."""
    parts = urlsplit(url)
    if parts.password is None:
        return url
    host = parts.hostname or ""
    netloc = f"{parts.username}:***@{host}" + (f":{parts.port}" if parts.port else "")
    return urlunsplit(parts._replace(netloc=netloc))


def check_url(url: str) -> str:
    if urlsplit(url).scheme not in ("postgresql", "postgres"):
        raise InvalidValue("database", redact(url), "must be a postgresql:// URL")
    return url


@lru_cache(maxsize=256)
def _pg_sql(sql: str) -> str:
    return sql.replace("%", "%%").replace("?", "%s")


def _psycopg() -> Any:
    try:
        import psycopg
    except ImportError:
        raise InvalidValue("database", "postgresql://...",
                           "the cluster store needs psycopg: pip install 'simguard[cluster]'"
                           ) from None
    return psycopg


class PostgresDatabase:
    """One psycopg connection, autocommit outside `transaction`."""

    dialect = "postgresql"

    def __init__(self, url: str, read_only: bool = False) -> None:
        psycopg = _psycopg()
        self.url = check_url(url)
        options = "-c default_transaction_read_only=on" if read_only else ""
        try:
            self.conn = psycopg.connect(url, autocommit=True, options=options)
        except psycopg.OperationalError as exc:
            raise InvalidValue("database", redact(url),
                               f"cannot connect: {str(exc).strip()}") from exc
        ensure_schema(self)

    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[Row]:
        with self.conn.cursor() as cur:
            cur.execute(_pg_sql(sql), tuple(args))
            return cur.fetchall() if cur.description is not None else []

    def run(self, sql: str, args: Sequence[Any] = ()) -> None:
        self.conn.execute(_pg_sql(sql), tuple(args))

    def many(self, sql: str, rows: Iterable[Sequence[Any]]) -> None:
        batch = [tuple(r) for r in rows]
        if batch:
            with self.conn.cursor() as cur:
                cur.executemany(_pg_sql(sql), batch)

    def insert(self, table: str, values: dict[str, Any]) -> int:
        sql = (f"INSERT INTO {table} ({', '.join(values)}) VALUES "
               f"({', '.join('?' * len(values))}) RETURNING id")
        return int(self.rows(sql, tuple(values.values()))[0][0])

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        with self.conn.transaction():
            yield

    def version(self) -> int:
        # the snapshot (xmin, xmax, transactions in progress) moves with every commit
        snap = self.rows("SELECT pg_current_snapshot()::text")[0][0]
        return zlib.crc32(str(snap).encode())

    def has_table(self, name: str) -> bool:
        return bool(self.rows("SELECT to_regclass(?) IS NOT NULL", (name,))[0][0])

    def try_lock(self, key: str, grace_s: float = LOCK_GRACE_S) -> bool:
        """A session-level advisory lock named by `key`, held until release or disconnect;
        False if another session still holds it after `grace_s`."""
        deadline = time.monotonic() + grace_s
        while True:
            if self.rows("SELECT pg_try_advisory_lock(?)", (_lock_id(key),))[0][0]:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)

    def unlock(self, key: str) -> None:
        self.rows("SELECT pg_advisory_unlock(?)", (_lock_id(key),))

    def close(self) -> None:
        self.conn.close()


def _lock_id(key: str) -> int:
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "big", signed=True)


def run_lock_key(run_id: str) -> str:
    return f"run:{run_id}"


def lock_run(db: PostgresDatabase, run_id: str) -> None:
    """Conflict when another process has the run open (its session holds the lock)."""
    if not db.try_lock(run_lock_key(run_id)):
        raise Conflict(f"run {run_id} is open in another process (database "
                       f"{redact(db.url)})")


def ensure_schema(db: PostgresDatabase) -> None:
    """Bring the database to HEAD_REVISION with alembic, once, whoever connects first; a
    database already there costs one query (alembic is imported only to migrate)."""
    if _revision(db) == HEAD_REVISION:
        return
    db.rows("SELECT pg_advisory_lock(?)", (MIGRATION_LOCK,))
    try:
        if _revision(db) != HEAD_REVISION:
            from service.storage.migrate import upgrade

            upgrade(db.url)
    finally:
        db.rows("SELECT pg_advisory_unlock(?)", (MIGRATION_LOCK,))


def _revision(db: PostgresDatabase) -> str | None:
    if not db.has_table("alembic_version"):
        return None
    found = db.rows("SELECT version_num FROM alembic_version")
    return str(found[0][0]) if found else None
