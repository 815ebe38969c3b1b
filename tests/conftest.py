import os
from dataclasses import replace
from pathlib import Path

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
# Workers in tests train what each test gives them: warming seeds ahead on an idle worker (on by
# default) is tested on its own, in tests/worker/test_warm_ahead.py.
os.environ.setdefault("PREWARM_SEEDS", "0")
torch.set_num_threads(1)

from backend.learner.config import (  # noqa: E402
    EvalConfig,
    FeedbackConfig,
    LDREConfig,
    PretrainConfig,
    RunConfig,
    SACConfig,
)


def tiny_config(tmp: Path, **overrides: object) -> RunConfig:
    """A point-reach run small enough to take seconds."""
    cfg = RunConfig(
        task="point-reach",
        seed=0,
        steps=400,
        demos=1,
        data_dir=str(tmp / "data"),
        checkpoint_interval=200,
        threads=1,
        sac=SACConfig(hidden_sizes=(32, 32), batch_size=32, buffer_capacity=20_000),
        ldre=LDREConfig(hidden_sizes=(16, 16), batch_size=32, pref_batch_size=4, update_interval=10),
        feedback=FeedbackConfig(prefs_per_round=4, query_interval=120, pool_size=6),
        pretrain=PretrainConfig(random_steps=80, entropy_steps=80),
        eval=EvalConfig(interval=200, episodes=2),
    )
    return replace(cfg, **overrides)  # type: ignore[arg-type]


@pytest.fixture
def tiny(tmp_path: Path) -> RunConfig:
    return tiny_config(tmp_path)


POSTGRES_URL = os.environ.get("AILP_TEST_POSTGRES", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


def _postgres_schema_url() -> tuple[str, str]:
    """A fresh schema in the test database, as a URL whose connections use it."""
    import uuid

    schema = f"t_{uuid.uuid4().hex[:12]}"
    return schema, f"{POSTGRES_URL}?options=-csearch_path%3D{schema}"


def _postgres_admin(sql: str) -> None:
    from sqlalchemy import create_engine, text

    engine = create_engine(POSTGRES_URL, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as conn:
            conn.execute(text(sql))
    finally:
        engine.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> object:
    """An empty database of each kind; PostgreSQL gets its own schema, dropped afterwards."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'ailp.db'}"
        return
    schema, url = _postgres_schema_url()
    _postgres_admin(f"CREATE SCHEMA {schema}")
    try:
        yield url
    finally:
        _postgres_admin(f"DROP SCHEMA {schema} CASCADE")


@pytest.fixture
def db(database_url: str) -> object:
    """(engine, sessionmaker) on a migrated database."""
    from storage.db import make_engine, make_sessionmaker, migrate

    engine = make_engine(database_url)
    migrate(engine)
    yield engine, make_sessionmaker(engine)
    engine.dispose()
