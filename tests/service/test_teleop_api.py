"""Tele-operation sessions from the dashboard: a viewer started on this machine with a session
token for one run, which stops when idle and takes its token with it; where the service starts
no viewers, the ``ailp teleop`` command with such a token."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from datetime import timedelta
from pathlib import Path
from typing import Any

import httpx
from fastapi.testclient import TestClient
from sqlalchemy import update

from backend.service.app import create_app
from backend.service.auth import hash_token, issue_token
from backend.settings import Settings
from storage.db import transaction
from storage.models import Role, RunStatus, Token, User, utcnow
from tests import factories as f
from tests.processes import LOOPBACK, free_port, wait_healthy, wait_until

ADMIN = "ailp_teleop-api-admin"


def _token_of(command: str) -> str:
    words = command.split()
    assert words[0].startswith("AILP_TOKEN=") and words[1:3] == ["ailp", "teleop"], command
    assert "--token" not in words  # never on a command line, where ps shows it
    return words[0].removeprefix("AILP_TOKEN=")


def test_without_local_viewers_the_command_carries_a_run_scoped_token(database_url: str, tmp_path: Path) -> None:
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        admin_token=ADMIN, teleop_local=False, teleop_public_url="https://teach.example")  # fmt: skip
    app = create_app(settings)
    with TestClient(app, base_url=LOOPBACK) as client:
        with transaction(app.state.sessionmaker) as s:
            admin = s.query(User).filter(User.role == Role.ADMIN).one()
            run, other, done = f.run(s, admin), f.run(s, admin), f.run(s, admin)
            done.status = RunStatus.COMPLETED
            teacher, teacher_token = f.user(s, Role.TEACHER, "ana")
            _outsider, outsider_token = f.user(s, Role.TEACHER, "bob")
            f.invite(s, teacher, run)
            f.invite(s, teacher, other)
            ids = (run.id, other.id, done.id)

        def h(tok: str) -> dict[str, str]:
            return {"Authorization": f"Bearer {tok}"}

        r = client.post(f"/api/runs/{ids[0]}/teleop", headers=h(teacher_token))
        assert r.status_code == 201, r.text
        body = r.json()
        assert body["url"] is None and body["idle_timeout_seconds"] is None and body["expires_at"]
        assert body["command"].startswith("AILP_TOKEN=ailp_")
        assert " ailp teleop --api https://teach.example --run" in body["command"]
        assert body["command"].endswith(f"--run {ids[0]}")
        session_token = _token_of(body["command"])
        # The session token sees its one run, as a teacher, even though its user sees two.
        assert [x["id"] for x in client.get("/api/runs", headers=h(session_token)).json()["runs"]] == [ids[0]]
        assert client.get(f"/api/runs/{ids[1]}", headers=h(session_token)).status_code == 404
        assert client.get(f"/api/runs/{ids[0]}/demonstrations", headers=h(session_token)).status_code == 200
        # An admin's session token has a teacher's rights only.
        admin_session = _token_of(client.post(f"/api/runs/{ids[0]}/teleop", headers=h(ADMIN)).json()["command"])
        assert client.post("/api/runs", headers=h(admin_session), json={"task": "point-reach"}).status_code == 403
        assert client.post(f"/api/runs/{ids[2]}/teleop", headers=h(ADMIN)).status_code == 409
        assert client.post(f"/api/runs/{ids[0]}/teleop", headers=h(outsider_token)).status_code == 404
        assert client.post("/api/runs/999/teleop", headers=h(ADMIN)).status_code == 404
        # A session token cannot mint its successor (and so outlive its TTL by chaining).
        r = client.post(f"/api/runs/{ids[0]}/teleop", headers=h(session_token))
        assert r.status_code == 403 and "session token" in r.json()["detail"]
        # One live session token per teacher and run: each new one replaces the last.
        for _ in range(5):
            newest = _token_of(client.post(f"/api/runs/{ids[0]}/teleop", headers=h(teacher_token)).json()["command"])
        with app.state.sessionmaker() as s:
            live = s.query(Token).filter(Token.user_id == teacher.id, Token.run_id == ids[0],
                                         Token.revoked_at.is_(None)).count()  # fmt: skip
        assert live == 1
        assert client.get("/api/me", headers=h(session_token)).status_code == 401
        assert client.get("/api/me", headers=h(newest)).status_code == 200


def test_an_expired_session_token_is_refused(database_url: str, tmp_path: Path) -> None:
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        admin_token=ADMIN)  # fmt: skip
    app = create_app(settings)
    with TestClient(app, base_url=LOOPBACK) as client:
        with transaction(app.state.sessionmaker) as s:
            admin = s.query(User).filter(User.role == Role.ADMIN).one()
            run = f.run(s, admin)
            token = issue_token(s, admin, run_id=run.id, ttl_seconds=3600)
            rid = run.id
        assert client.get(f"/api/runs/{rid}", headers={"Authorization": f"Bearer {token}"}).status_code == 200
        # Move the expiry into the past rather than sleep through a short TTL: a loaded machine can
        # take longer than any short TTL between issuing the token and the first request.
        past = utcnow() - timedelta(seconds=1)
        with transaction(app.state.sessionmaker) as s:
            s.execute(update(Token).where(Token.token_hash == hash_token(token)).values(expires_at=past))
        time.sleep(0.1 + settings.token_cache_seconds)
        r = client.get(f"/api/runs/{rid}", headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 401 and "expired" in r.json()["detail"]


def _cmdline(proc: Path) -> str:
    try:
        return (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_a_started_viewer_stops_when_idle_and_its_token_with_it(tmp_path: Path) -> None:
    port = free_port()
    env = {**os.environ, "DATABASE_URL": f"sqlite:///{tmp_path / 'db.sqlite'}", "ARTIFACT_DIR": str(tmp_path / "a"),
           "DATA_DIR": str(tmp_path / "d"), "ADMIN_TOKEN": ADMIN, "PORT": str(port), "WORKERS": "0",
           "TELEOP_IDLE_SECONDS": "4"}  # fmt: skip
    api = f"http://127.0.0.1:{port}"
    http = httpx.Client(base_url=api, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=90)
    with (tmp_path / "serve.log").open("wb") as log:
        serve = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    try:
        wait_healthy(api)
        rid = http.post("/api/runs", json={"task": "point-reach", "demos": 0}).json()["id"]
        teacher = http.post(f"/api/runs/{rid}/invites", json={"name": "ana", "role": "teacher"}).json()["token"]
        as_teacher: dict[str, Any] = {"headers": {"Authorization": f"Bearer {teacher}"}}
        r = http.post(f"/api/runs/{rid}/teleop", **as_teacher)
        assert r.status_code == 201, r.text
        body = r.json()
        assert body["url"].startswith("http://127.0.0.1:") and body["idle_timeout_seconds"] == 4
        viewer_port = int(body["url"].rstrip("/").rsplit(":", 1)[1])
        page = httpx.get(body["url"], timeout=10)
        assert page.status_code == 200 and "<html" in page.text.lower()  # viser's page, served locally
        token = _token_of(body["command"])
        assert httpx.get(f"{api}/api/runs/{rid}", headers={"Authorization": f"Bearer {token}"}).status_code == 200
        # The viewer's own command line (what ps shows every user) does not hold its token.
        viewers = [p for p in Path("/proc").glob("[0-9]*") if _cmdline(p).count("teleop") and f"{viewer_port}" in
                   _cmdline(p)]  # fmt: skip
        assert viewers and all(token not in _cmdline(p) for p in viewers)
        # Asking again while it runs gives the same viewer.
        assert http.post(f"/api/runs/{rid}/teleop", **as_teacher).json()["url"] == body["url"]

        def refused() -> bool:
            resp = httpx.get(f"{api}/api/runs/{rid}", headers={"Authorization": f"Bearer {token}"})
            return resp.status_code == 401

        wait_until(refused, 60, "the idle viewer's token to be revoked", every=0.5)
        assert not _listening(viewer_port)
        # A new request starts a new viewer with a new token.
        again = http.post(f"/api/runs/{rid}/teleop", **as_teacher).json()
        assert _token_of(again["command"]) != token
    finally:
        os.killpg(serve.pid, signal.SIGTERM)
        serve.wait(60)


def test_a_stopped_viewers_token_is_revoked_even_if_the_database_fails_at_first(
    database_url: str, tmp_path: Path, monkeypatch: Any, caplog: Any
) -> None:
    """The reaper thread retries the revocation (each failure logged) instead of dying with the
    token still valid for hours."""
    from backend.service import teleop
    from storage.db import make_engine, make_sessionmaker, migrate

    engine = make_engine(database_url)
    migrate(engine)
    factory = make_sessionmaker(engine)
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN, "admin")
        run = f.run(s, admin)
        token = issue_token(s, admin, run_id=run.id, ttl_seconds=3600)
        ids = (admin.id, run.id)
    calls = {"n": 0}

    def flaky() -> Any:
        calls["n"] += 1
        if calls["n"] <= 2:
            raise ConnectionError("database restarting")
        return factory()

    monkeypatch.setattr(teleop, "_pause", lambda _s: None)
    evicted: list[str] = []
    sessions = teleop.TeleopSessions(flaky, idle_seconds=1, token_seconds=3600, evict=evicted.append)
    viewer = teleop.TeleopSession(ids[1], ids[0], 0, token, hash_token(token), None, None, None)  # type: ignore[arg-type]
    sessions._end(viewer)
    with factory() as s:
        tok = s.query(Token).filter(Token.token_hash == hash_token(token)).one()
        assert tok.revoked_at is not None
    assert calls["n"] == 3 and evicted == [hash_token(token)]
    assert sum("revoking the token" in r.getMessage() for r in caplog.records) == 2
    engine.dispose()
