"""The stores the storage contract runs against: the embedded one in a temporary directory, and
a fresh PostgreSQL database per test (made from a migrated template: alembic runs once) on the
server SIMGUARD_TEST_POSTGRES names (`.ci/postgres.sh` starts one). Without that variable the
PostgreSQL cases skip, saying so."""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

import pytest

from service.storage.location import StoreLocation

ENV = "SIMGUARD_TEST_POSTGRES"
TEMPLATE = "simguard_contract_template"
SKIP_REASON = (f"no PostgreSQL server: set {ENV}=postgresql://user@host:port/db "
               f"(.ci/postgres.sh start DIR prints one)")


def server_url() -> str:
    url = os.environ.get(ENV, "")
    if not url:
        pytest.skip(SKIP_REASON)
    return url


def _with_db(url: str, name: str) -> str:
    return urlunsplit(urlsplit(url)._replace(path=f"/{name}"))


def _admin(url: str):  # type: ignore[no-untyped-def]
    import psycopg

    return psycopg.connect(url, autocommit=True)


def _template(url: str) -> None:
    """The template database, migrated to the head revision (made once per server)."""
    from service.storage.postgres import PostgresDatabase

    with _admin(url) as conn:
        if conn.execute("SELECT 1 FROM pg_database WHERE datname=%s", (TEMPLATE,)).fetchone():
            return
        conn.execute(f"CREATE DATABASE {TEMPLATE}")
    PostgresDatabase(_with_db(url, TEMPLATE)).close()  # runs the migrations


def fresh_database() -> str:
    """The URL of a new, empty, migrated database (drop it with `drop_database`)."""
    url = server_url()
    _template(url)
    name = f"simguard_t_{secrets.token_hex(6)}"
    with _admin(url) as conn:
        conn.execute(f"CREATE DATABASE {name} TEMPLATE {TEMPLATE}")
    return _with_db(url, name)


def drop_database(db_url: str) -> None:
    name = urlsplit(db_url).path.lstrip("/")
    with _admin(server_url()) as conn:
        conn.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


def new_store(kind: str, data_dir: Path) -> StoreLocation:
    return StoreLocation(data_dir, fresh_database() if kind == "postgres" else None)


def forget_store(where: StoreLocation) -> None:
    if where.database is not None:
        drop_database(where.database)


STORE_KINDS = ["embedded", pytest.param("postgres", marks=pytest.mark.postgres)]


def corrupt_blob(where: StoreLocation, run_id: str, path: str, keep_bytes: int | None = None,
                 flip_at: int | None = None) -> str:
    """Truncate a stored blob to `keep_bytes` or flip one byte at `flip_at`, behind the
    store's back; the name CorruptFile gives it."""
    if where.database is None:
        file = where.run_dir(run_id) / path
        data = bytearray(file.read_bytes())
        file.write_bytes(_mutate(data, keep_bytes, flip_at))
        return str(file)
    with _admin(where.database) as conn:
        (data,) = conn.execute("SELECT data FROM blobs WHERE run_id=%s AND path=%s",
                               (run_id, path)).fetchone()
        conn.execute("UPDATE blobs SET data=%s WHERE run_id=%s AND path=%s",
                     (_mutate(bytearray(data), keep_bytes, flip_at), run_id, path))
    return f"blobs/{run_id}/{path}"


def _mutate(data: bytearray, keep_bytes: int | None, flip_at: int | None) -> bytes:
    if keep_bytes is not None:
        del data[keep_bytes:]
    if flip_at is not None:
        data[flip_at] ^= 0xFF
    return bytes(data)
