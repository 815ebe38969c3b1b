from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from storage.db import make_engine, migrate
from storage.models import Base


def test_migrations_create_exactly_the_models(database_url: str) -> None:
    engine = make_engine(database_url)
    try:
        migrate(engine)
        migrate(engine)  # a second start changes nothing
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
            tables = set(inspect(conn).get_table_names())
        assert diff == []
        expected = {"users", "tokens", "run_access", "runs", "trajectories", "queries", "labels", "demonstrations",
                    "checkpoints", "metrics", "events", "alembic_version", "query_items"}  # fmt: skip
        assert tables == expected
    finally:
        engine.dispose()


def test_sqlite_runs_in_wal_mode(tmp_path: object) -> None:
    from pathlib import Path

    engine = make_engine(f"sqlite:///{Path(str(tmp_path)) / 'x.db'}")
    try:
        with engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    finally:
        engine.dispose()


def test_concurrent_first_starts_migrate_once(database_url: str) -> None:
    import threading

    errors: list[BaseException] = []

    def start() -> None:
        engine = make_engine(database_url)
        try:
            migrate(engine)
        except BaseException as exc:
            errors.append(exc)
        finally:
            engine.dispose()

    threads = [threading.Thread(target=start) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors


def _insert(conn: object, table: str, **values: object) -> int:
    """A row with ``values`` and a plain value in every other required column."""
    from datetime import UTC, datetime

    import sqlalchemy as sa

    t = sa.Table(table, sa.MetaData(), autoload_with=conn)  # type: ignore[arg-type]
    row = dict(values)
    for col in t.columns:
        if col.name in row or col.nullable or col.server_default is not None or col.primary_key:
            continue
        python = col.type.python_type
        row[col.name] = {int: 0, str: "x", float: 0.0, bool: False, dict: {}}.get(python, datetime.now(UTC))
    result = conn.execute(t.insert().values(**row))  # type: ignore[attr-defined]
    return int(result.inserted_primary_key[0])


def test_the_typed_responses_migration_keeps_every_label(database_url: str) -> None:
    """A version-5 database with labelled pairs: after the upgrade each pair is two query items
    in order and each label its typed response; the downgrade gives the same pairs and labels."""
    import sqlalchemy as sa

    engine = make_engine(database_url)
    try:
        migrate(engine, "0005")
        labels = ["first", "second", "equal", "skip", "first"]
        with engine.begin() as conn:
            user = _insert(conn, "users", role="teacher")
            run = _insert(conn, "runs", owner_id=user, status="running", config={})
            trajs = [_insert(conn, "trajectories", run_id=run, kind="rollout", clip_status="ready") for _ in range(6)]
            pairs = [(trajs[i], trajs[(i + 1) % 6]) for i in range(len(labels))]
            for (a, b), label in zip(pairs, labels, strict=True):
                q = _insert(conn, "queries", run_id=run, first_id=a, second_id=b, status="answered")
                _insert(conn, "labels", query_id=q, run_id=run, user_id=user, label=label)
        migrate(engine)
        with engine.connect() as conn:
            items = conn.execute(
                sa.text("SELECT query_id, position, trajectory_id FROM query_items ORDER BY 1, 2")
            ).all()
            got = sa.Table("labels", sa.MetaData(), autoload_with=conn)
            responses = [r[0] for r in conn.execute(sa.select(got.c.response).order_by(got.c.id))]
            versions = {r[0] for r in conn.execute(sa.text("SELECT response_version FROM labels"))}
            kinds = {r[0] for r in conn.execute(sa.text("SELECT kind FROM queries"))}
        assert [tuple(t for _, _, t in items[i : i + 2]) for i in range(0, len(items), 2)] == pairs
        assert responses == [
            {"kind": "preference", "choice": "first"},
            {"kind": "preference", "choice": "second"},
            {"kind": "preference", "choice": "equal"},
            {"kind": "cant_tell"},
            {"kind": "preference", "choice": "first"},
        ]
        assert versions == {1} and kinds == {"preference"}
        migrate_down(engine, "0005")
        with engine.connect() as conn:
            back = conn.execute(sa.text("SELECT q.first_id, q.second_id, l.label FROM labels l "
                                        "JOIN queries q ON q.id = l.query_id ORDER BY l.id")).all()  # fmt: skip
        assert [(a, b, lab) for a, b, lab in back] == [(a, b, lab) for (a, b), lab in zip(pairs, labels, strict=True)]
    finally:
        engine.dispose()


def migrate_down(engine: object, revision: str) -> None:
    from alembic import command
    from alembic.config import Config

    from storage.db import MIGRATIONS_DIR

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.connect() as conn:  # type: ignore[attr-defined]
        if conn.dialect.name == "sqlite":  # as storage.db.migrate does: batch rebuilds must not cascade
            conn.connection.dbapi_connection.execute("PRAGMA foreign_keys=OFF")
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, revision)
        conn.commit()
        if conn.dialect.name == "sqlite":
            conn.connection.dbapi_connection.execute("PRAGMA foreign_keys=ON")
