"""Alembic environment: migrations run on the connection handed in by ``storage.db.migrate``
(or, from the alembic CLI, on ``DATABASE_URL``)."""

from __future__ import annotations

import os

from alembic import context
from sqlalchemy import Connection

from storage.models import Base

config = context.config
target_metadata = Base.metadata


def _run(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=connection.dialect.name == "sqlite",
    )
    with context.begin_transaction():
        context.run_migrations()


connection = config.attributes.get("connection")
if connection is not None:
    _run(connection)
else:
    from storage.db import make_engine

    engine = make_engine(os.environ.get("DATABASE_URL", "sqlite:///data/ailp.db"))
    with engine.connect() as conn:
        _run(conn)
