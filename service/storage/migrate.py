"""alembic's upgrade of a PostgreSQL database to the newest schema revision
(service/storage/migrations); `python -m service.storage.migrate URL` does it by hand."""

from __future__ import annotations

import sys
from pathlib import Path

MIGRATIONS = Path(__file__).with_name("migrations")


def sqlalchemy_url(url: str) -> str:
    """SQLAlchemy's name for the same database through psycopg 3."""
    scheme, rest = url.split("://", 1)
    return f"postgresql+psycopg://{rest}" if scheme in ("postgresql", "postgres") else url


def alembic_config(url: str) -> object:
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", sqlalchemy_url(url).replace("%", "%%"))
    return cfg


def upgrade(url: str, revision: str = "head") -> None:
    from alembic import command

    command.upgrade(alembic_config(url), revision)  # type: ignore[arg-type]


if __name__ == "__main__":
    upgrade(sys.argv[1])
