"""The storage schema, once, as SQLAlchemy Core tables: the Run store's tables (`STORE`), the
daemon's records (`DAEMON`) and, in PostgreSQL only, the blobs the embedded store keeps as
files (`BLOBS`).

PostgreSQL gets them through alembic (service/storage/migrations). The embedded store must
start without importing SQLAlchemy, so its SQLite DDL is generated from these tables into
service/storage/sqlite_ddl.py (`python -m service.storage.schema` rewrites it; a test checks
that it is current).
"""

from __future__ import annotations

import sys
from pathlib import Path

from sqlalchemy import (
    BigInteger,
    Column,
    Double,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    PrimaryKeyConstraint,
    Table,
    Text,
    text,
)
from sqlalchemy.dialects import sqlite
from sqlalchemy.schema import CreateIndex, CreateTable

# 64-bit in PostgreSQL (frames and byte counts outgrow 32 bits); SQLite's INTEGER is 64-bit
# already and only `INTEGER PRIMARY KEY` may AUTOINCREMENT.
Int = BigInteger().with_variant(Integer(), "sqlite")


def _req(name: str, kind: object) -> Column:
    return Column(name, kind, nullable=False)


def _id() -> Column:
    return Column("id", Int, primary_key=True, autoincrement=True)


STORE = MetaData()
Table("runs", STORE,
      Column("id", Text, primary_key=True), _req("env_id", Text), _req("created", Double),
      _req("config", Text), Column("frame", Int, nullable=False, server_default=text("0")),
      Column("pending_reseed", Int), _req("status", Text))
Table("checkpoints", STORE,
      _req("run_id", Text), _req("frame", Int), _req("added", Int), _req("size", Int),
      _req("digest", Text), _req("path", Text), _req("sha256", Text), _req("bytes", Int),
      _req("reason", Text), _req("created", Double), PrimaryKeyConstraint("run_id", "frame"))
Table("blocks", STORE,
      _req("run_id", Text), _req("idx", Int), _req("seq_lo", Int), _req("seq_hi", Int),
      _req("frame_lo", Int), _req("frame_hi", Int), _req("path", Text), _req("sha256", Text),
      _req("bytes", Int), PrimaryKeyConstraint("run_id", "idx"))
Table("weights", STORE,
      _req("run_id", Text), _req("idx", Int), _req("path", Text), _req("sha256", Text),
      _req("bytes", Int), PrimaryKeyConstraint("run_id", "idx"))
Table("violations", STORE,
      _id(), _req("run_id", Text), _req("frame", Int), _req("episode", Int),
      _req("detector", Text), Column("severity", Double), _req("message", Text),
      _req("evidence", Text), _req("action", Text), Column("restore_id", Int),
      _req("created", Double), Index("violations_run", "run_id", "frame"),
      sqlite_autoincrement=True)
Table("restores", STORE,
      _id(), _req("run_id", Text), _req("created", Double), _req("reason", Text),
      Column("violation_id", Int), _req("mode", Text), _req("target_frame", Int),
      Column("checkpoint_frame", Int), Column("paper_case", Int), _req("frame_before", Int),
      _req("frame_after", Int), _req("frames_discarded", Int), _req("quarantined", Int),
      _req("weights_source", Text), _req("seconds", Double), _req("reseed", Int),
      sqlite_autoincrement=True)
Table("metrics", STORE,
      _req("run_id", Text), _req("frame", Int), _req("episode", Int),
      _req("episode_return", Double), _req("length", Int), _req("epsilon", Double),
      Index("metrics_run", "run_id", "frame"))
Table("quarantine", STORE,
      _id(), _req("run_id", Text), _req("frame", Int), _req("episode", Int),
      _req("reason", Text), Column("restore_id", Int), _req("data", LargeBinary),
      sqlite_autoincrement=True)
Table("episodes", STORE,
      _req("run_id", Text), _req("episode", Int), _req("first_frame", Int), _req("seed", Int),
      PrimaryKeyConstraint("run_id", "episode"))
Table("capsules", STORE,
      _req("run_id", Text), _req("violation_id", Int), _req("frame", Int),
      _req("first_frame", Int), _req("steps", Int), _req("at", Int), _req("complete", Int),
      _req("path", Text), _req("sha256", Text), _req("bytes", Int),
      PrimaryKeyConstraint("run_id", "violation_id"))

DAEMON = MetaData()
Table("daemon_runs", DAEMON,
      Column("id", Text, primary_key=True), _req("state", Text), Column("error", Text),
      Column("total_frames", Int), _req("memory_bytes", Int), _req("created", Double),
      _req("updated", Double), Column("status", Text, nullable=False, server_default=text("'{}'")),
      Column("deleted", Int, nullable=False, server_default=text("0")))
Table("samples", DAEMON,
      _req("run_id", Text), _req("frame", Int), _req("episode", Int),
      Column("episode_return", Double), Column("loss", Double), _req("epsilon", Double),
      _req("fps", Double), _req("t", Double), Index("samples_run", "run_id", "frame"))

# PostgreSQL only: the bytes of what the embedded store writes as files under runs/<id>/,
# keyed by the same relative path its row names (checkpoints/..., blocks/..., ...).
BLOBS = MetaData()
Table("blobs", BLOBS,
      _req("run_id", Text), _req("path", Text), _req("data", LargeBinary),
      PrimaryKeyConstraint("run_id", "path"))


def all_tables() -> MetaData:
    """Every table PostgreSQL holds (what alembic's migrations must arrive at)."""
    merged = MetaData()
    for meta in (STORE, DAEMON, BLOBS):
        for table in meta.tables.values():
            table.to_metadata(merged)
    return merged


def sqlite_ddl(meta: MetaData) -> str:
    """CREATE ... IF NOT EXISTS for every table and index: opening a data directory written by
    an older version adds what it lacks and leaves the rest as it is."""
    dialect = sqlite.dialect()
    out = []
    for table in meta.sorted_tables:
        out.append(CreateTable(table, if_not_exists=True).compile(dialect=dialect))
        out += [CreateIndex(i, if_not_exists=True).compile(dialect=dialect)
                for i in sorted(table.indexes, key=lambda i: str(i.name))]
    lines = [line.strip() for ddl in out for line in (str(ddl).strip() + ";").splitlines()]
    return "".join(("    " if not line.startswith(("CREATE", ")")) else "") + line + "\n"
                   for line in lines if line)


GENERATED = Path(__file__).with_name("sqlite_ddl.py")


def render_sqlite_module() -> str:
    return (f'"""Generated from service/storage/schema.py by `python -m service.storage.schema`:'
            f' do not edit.\nThe SQLite DDL of the embedded store, without importing '
            f'SQLAlchemy at start-up."""\n\nSTORE_DDL = """\n{sqlite_ddl(STORE)}"""\n\n'
            f'DAEMON_DDL = """\n{sqlite_ddl(DAEMON)}"""\n')


if __name__ == "__main__":
    GENERATED.write_text(render_sqlite_module())
    print(f"wrote {GENERATED}", file=sys.stderr)
