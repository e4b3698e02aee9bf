"""alembic's environment for the cluster store's PostgreSQL schema (service/storage/schema.py
is the target metadata: `alembic revision --autogenerate` diffs against it)."""

from __future__ import annotations

import os

from alembic import context
from sqlalchemy import create_engine, pool

from service.storage.migrate import sqlalchemy_url
from service.storage.schema import all_tables

config = context.config
url = config.get_main_option("sqlalchemy.url") or sqlalchemy_url(
    os.environ.get("SIMGUARD_DATABASE", ""))
target = all_tables()

if context.is_offline_mode():
    context.configure(url=url, target_metadata=target, literal_binds=True)
    with context.begin_transaction():
        context.run_migrations()
else:
    engine = create_engine(url, poolclass=pool.NullPool)
    with engine.connect() as connection:
        context.configure(connection=connection, target_metadata=target)
        with context.begin_transaction():
            context.run_migrations()
    engine.dispose()
