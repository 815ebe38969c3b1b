from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.render import ClipSettings, make_frame_renderer, render_clip
from backend.service.app import create_app
from backend.settings import Settings
from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.models import Role, Run
from tests import factories as f
from tests.processes import LOOPBACK

ADMIN = "ailp_test-admin-token"


@pytest.fixture(scope="session")
def point_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("clip") / "clip.mp4"
    with make_frame_renderer("point-reach", 64, 48) as r:
        render_clip(r, f.point_reach_trajectory(0), out, ClipSettings(64, 48, 1, 20))
    return out


class Api:
    """A TestClient with the tokens of each role and a run with ready pairs."""

    def __init__(self, client: TestClient, factory: Any, artifacts: ArtifactStore) -> None:
        self.client = client
        self.factory = factory
        self.artifacts = artifacts
        self.tokens: dict[str, str] = {"admin": ADMIN}
        self.ids: dict[str, int] = {}

    def h(self, who: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[who]}"}

    def get(self, path: str, who: str = "admin", **kw: Any) -> Any:
        return self.client.get(path, headers=self.h(who), **kw)

    def post(self, path: str, who: str = "admin", **kw: Any) -> Any:
        return self.client.post(path, headers=self.h(who), **kw)


@pytest.fixture
def api(database_url: str, tmp_path: Path, point_clip: Path) -> Any:
    settings = Settings(
        database_url=database_url,
        artifact_dir=tmp_path / "art",
        data_dir=tmp_path / "data",
        admin_token=ADMIN,
        max_upload_bytes=2_000_000,
    )
    app = create_app(settings)
    with TestClient(app, base_url=LOOPBACK) as client:
        a = Api(client, app.state.sessionmaker, app.state.artifacts)
        with transaction(a.factory) as s:
            from sqlalchemy import select

            from storage.models import User

            admin = s.scalars(select(User).where(User.role == Role.ADMIN)).one()
            run = f.run(s, admin)
            other = f.run(s, admin)
            for who, role in (("teacher", Role.TEACHER), ("teacher2", Role.TEACHER), ("oracle", Role.ORACLE),
                              ("outsider", Role.TEACHER)):  # fmt: skip
                u, tok = f.user(s, role, who)
                a.tokens[who] = tok
                if who != "outsider":
                    f.invite(s, u, run)
                else:
                    f.invite(s, u, other)
            for i in range(3):
                f.query(s, a.artifacts, run, i, priority=i, clip=point_clip)
            a.ids = {"run": run.id, "other": other.id}
            assert isinstance(run, Run)
        yield a
