"""One schema for both stores: the embedded store's SQLite DDL is generated from the SQLAlchemy
tables (and current), alembic's migrations arrive at exactly those tables in PostgreSQL, and
the embedded store starts without importing SQLAlchemy, alembic or psycopg."""

from __future__ import annotations

import subprocess
import sys

import pytest
from store_support import forget_store, new_store

from service.storage.postgres import HEAD_REVISION


def test_the_sqlite_ddl_is_generated_from_the_schema_and_current() -> None:
    pytest.importorskip("sqlalchemy")
    from service.storage.schema import GENERATED, render_sqlite_module

    assert GENERATED.read_text() == render_sqlite_module(), (
        "service/storage/sqlite_ddl.py is stale: run python -m service.storage.schema")


def test_the_newest_migration_is_the_revision_the_store_expects() -> None:
    pytest.importorskip("alembic")
    from alembic.script import ScriptDirectory

    from service.storage.migrate import MIGRATIONS, alembic_config

    scripts = ScriptDirectory.from_config(alembic_config("postgresql://unused/db"))  # type: ignore[arg-type]
    assert str(MIGRATIONS) == scripts.dir
    assert scripts.get_heads() == [HEAD_REVISION]


def test_the_embedded_store_imports_no_cluster_library(tmp_path: object) -> None:
    code = ("import sys; from service.storage.location import StoreLocation; "
            "from service.runs_table import list_runs; "
            f"StoreLocation({str(tmp_path)!r}).store_rows().close(); "
            f"list_runs({str(tmp_path)!r}); "
            "print(sorted(m for m in ('sqlalchemy', 'alembic', 'psycopg') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.postgres
def test_migrations_arrive_at_the_schema_tables(tmp_path: object) -> None:
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext
    from sqlalchemy import create_engine

    from service.storage.migrate import sqlalchemy_url
    from service.storage.schema import all_tables

    where = new_store("postgres", tmp_path)  # type: ignore[arg-type]
    assert where.database is not None
    engine = create_engine(sqlalchemy_url(where.database))
    try:
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), all_tables())
            version = conn.exec_driver_sql("SELECT version_num FROM alembic_version").scalar()
    finally:
        engine.dispose()
        forget_store(where)
    assert diff == []
    assert version == HEAD_REVISION
