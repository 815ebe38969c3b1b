"""No input gets a 5xx: ids beyond any column, NaN and Infinity, absurd configurations, huge
bodies; errors are short and shaped as the schema says; tokens can be revoked; headers."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.service.app import create_app
from backend.settings import Settings
from storage.db import transaction
from storage.models import Role, Run, RunAccess, RunStatus
from tests.factories import FIRST
from tests.processes import LOOPBACK
from tests.service.conftest import ADMIN

HUGE = 99999999999999999999999  # beyond 64 bits


def test_ids_beyond_any_column_are_404_and_other_integers_422(api: Any) -> None:
    rid = api.ids["run"]
    for method, path in [
        ("GET", f"/api/runs/{HUGE}"),
        ("POST", f"/api/runs/{HUGE}/pause"),
        ("GET", f"/api/runs/{HUGE}/metrics"),
        ("GET", f"/api/runs/{HUGE}/events"),
        ("GET", f"/api/runs/{HUGE}/demonstrations"),
        ("GET", f"/api/queries/{HUGE}"),
        ("POST", f"/api/queries/{HUGE}/answer"),
        ("GET", f"/api/clips/{HUGE}"),
        ("DELETE", f"/api/demonstrations/{HUGE}"),
        ("POST", f"/api/tokens/{HUGE}/revoke"),
        ("DELETE", f"/api/runs/{rid}/invites/{HUGE}"),
        ("GET", f"/api/runs/{-HUGE}"),
        ("GET", "/api/runs/0"),
    ]:
        body = {"response": FIRST} if path.endswith("/answer") else None
        r = api.client.request(method, path, headers=api.h("admin"), json=body)
        assert r.status_code == 404, (method, path, r.status_code, r.text)
    assert api.get("/api/queries/next", "teacher", params={"run_id": HUGE}).status_code == 404
    assert api.post("/api/queries/undo", "teacher", json={"run_id": HUGE}).status_code == 404
    for path, params in [
        (f"/api/runs/{rid}/metrics", {"since_env_steps": HUGE}),
        (f"/api/runs/{rid}/events", {"after": HUGE}),
        ("/api/queries/next", {"exclude": [HUGE]}),
    ]:
        r = api.get(path, "teacher", params=params)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"][0] == "query", (path, r.text)
    # A browser's Last-Event-ID that is not one of ours is ignored (the stream starts anew).
    for junk in (str(HUGE), "null", "x"):
        r = api.client.get(f"/api/runs/{rid}/events", headers={**api.h("teacher"), "Last-Event-ID": junk},
                           params={"timeout": 0.3})  # fmt: skip
        assert r.status_code == 200
    assert api.get("/api/queries/next", "teacher", params={"exclude": ["0.0"]}).status_code == 422
    assert api.get("/api/queries/undo", "teacher").status_code == 405  # not "undo is not an integer"


def _raw(api: Any, path: str, text: str, who: str = "admin") -> Any:
    return api.client.post(path, headers={**api.h(who), "Content-Type": "application/json"}, content=text)


def test_nan_and_infinity_are_422_naming_the_field(api: Any) -> None:
    for text, field in [
        ('{"task": "point-reach", "steps": 100, "alpha": NaN}', ["body", "alpha"]),
        ('{"task": "point-reach", "steps": Infinity}', ["body", "steps"]),
        ('{"task": "point-reach", "alpha": 1e999}', ["body", "alpha"]),
        ('{"task": "point-reach", "config": {"sac": {"lr": NaN}}}', ["body", "config", "sac", "lr"]),
    ]:
        r = _raw(api, "/api/runs", text)
        assert r.status_code == 422, (text, r.text)
        assert r.json()["detail"][0]["loc"] == field, (text, r.json())
    q = api.get("/api/queries/next", "teacher").json()["query"]
    r = _raw(
        api,
        f"/api/queries/{q['id']}/answer",
        '{"response": {"kind": "preference", "choice": "first"}, "time_taken_ms": NaN}',
        "teacher",
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "time_taken_ms"]


@pytest.mark.parametrize(
    ("body", "loc", "words"),
    [
        ({"alpha": float("inf")}, ["body", "alpha"], ""),
        ({"config": {"sac": {"lr": 1e400}}}, ["body", "config", "sac", "lr"], ""),
        ({"task": "CartPole-v1"}, ["body", "task"], "continuous (Box)"),
        ({"config": {"sac": {"hidden_sizes": [1e7, 1e7]}}}, ["body", "config", "sac", "hidden_sizes"], "[1, 4096]"),
        ({"config": {"sac": {"hidden_sizes": [10**7]}}}, ["body", "config", "sac", "hidden_sizes"], "[1, 4096]"),
        ({"config": {"sac": {"buffer_capacity": 10**12}}}, ["body", "config", "sac", "buffer_capacity"], "[1, "),
        ({"config": {"eval": {"episodes": 10**9}}}, ["body", "config", "eval", "episodes"], "[0, 1000]"),
        ({"seed": 2**100}, ["body", "seed"], ""),
        ({"config": {"seed": 2**100}}, ["body", "config", "seed"], "give it as the top-level field seed"),
        ({"config": {"ldre": {"alpha": 2}}}, ["body", "config", "ldre", "alpha"], "top-level field alpha"),
        ({"config": {"ldre": {"margin": -1}}}, ["body", "config", "ldre", "margin"], "[0, 1000]"),
        ({"config": {"eval": {"interval": 0.5}}}, ["body", "config", "eval", "interval"], "expected int"),
        ({"config": {"teacher": "oracle"}}, ["body", "config", "teacher"], "set by the server"),
        ({"task": "Pendulum-v1"}, ["body", "demos"], "no scripted expert"),
        ({"config": {"nonsense": 1}}, ["body", "config", "nonsense"], "not a config field"),
        (
            {"config": {"sac": {"log_std_bounds": [2, -5]}}},
            ["body", "config", "sac", "log_std_bounds"],
            "element 0 must be in [-20, 0]",
        ),
    ],
)
def test_absurd_configurations_are_refused(api: Any, body: dict[str, Any], loc: list[str], words: str) -> None:
    text = json.dumps({"task": "point-reach", "steps": 100, **body}).replace("Infinity", "1e999")
    r = _raw(api, "/api/runs", text)
    assert r.status_code == 422, r.text
    (err,) = r.json()["detail"]
    assert err["loc"] == loc and words in err["msg"], err
    with api.factory() as s:
        assert s.query(Run).count() == 2  # nothing was created (the fixture's two runs)


def test_a_422_never_echoes_the_input(api: Any) -> None:
    r = api.post("/api/runs", json={"task": "point-reach", "name": "x" * 1_000_000})
    assert r.status_code == 422 and len(r.content) < 2000 and "xxxxxxxx" not in r.text
    r = api.post("/api/runs", json={"task": "y" * 1_000_000})
    assert r.status_code == 422 and len(r.content) < 2000
    r = api.post("/api/runs", json={"task": "point-reach", "config": {"z" * 100_000: 1}})
    assert r.status_code == 422 and len(r.content) < 2000


def test_teachers_see_a_short_error_and_the_admin_the_detail(api: Any) -> None:
    secret = "OperationalError: (sqlite3) near SELECT: /srv/data/artifacts/runs/1/checkpoint.pt"
    with transaction(api.factory) as s:
        run = s.get(Run, api.ids["run"])
        assert run is not None
        run.status, run.error = RunStatus.FAILED, secret
    teacher = api.get(f"/api/runs/{api.ids['run']}", "teacher").json()["error"]
    assert "/" not in teacher and "SELECT" not in teacher and teacher.count(".") == 1
    assert api.get(f"/api/runs/{api.ids['run']}").json()["error"] == secret
    listed = api.get("/api/runs", "teacher").json()["runs"]
    assert all(r["error"] is None or "/" not in r["error"] for r in listed)


def test_security_headers_on_the_api_and_the_ui(api: Any) -> None:
    for path in ("/api/health", "/api/runs/1", "/api/nothing-here"):
        h = api.client.get(path).headers
        assert h["x-content-type-options"] == "nosniff" and h["referrer-policy"] == "no-referrer"
        assert "frame-ancestors 'none'" in h["content-security-policy"]
        assert "script-src 'self'" in h["content-security-policy"]
        # The app's own time, for a latency measured outside to be split (bench/api_latency.py).
        assert re.fullmatch(r"app;dur=\d+\.\d", h["server-timing"]), h["server-timing"]


def _app(tmp_path: Path, database_url: str, **settings: Any) -> Any:
    s = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                 admin_token=ADMIN, **settings)  # fmt: skip
    return create_app(s)


def test_a_request_for_a_foreign_host_is_refused(tmp_path: Path, database_url: str, monkeypatch: Any) -> None:
    admin = {"Authorization": f"Bearer {ADMIN}"}
    with TestClient(_app(tmp_path, database_url), base_url=LOOPBACK) as c:
        assert c.get("/api/health").status_code == 200
        assert c.get("/api/health", headers={"Host": "localhost:8000"}).status_code == 200
        for host in ("evil.example", "127.0.0.1.evil.example", "evil.example:8000"):
            r = c.get("/api/runs", headers={**admin, "Host": host})
            assert r.status_code == 400 and "host" in r.text.lower(), (host, r.status_code)
            assert c.get("/", headers={"Host": host}).status_code == 400  # the UI too
    # A server reached by a name lists it, from the environment as a comma-separated list.
    monkeypatch.setenv("ALLOWED_HOSTS", "teach.example.org, localhost")
    named = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data")
    assert named.allowed_hosts == ["teach.example.org", "localhost"]
    with TestClient(create_app(named), base_url="http://teach.example.org") as c:
        assert c.get("/api/health").status_code == 200
        assert c.get("/api/health", headers={"Host": "127.0.0.1"}).status_code == 400
    monkeypatch.setenv("ALLOWED_HOSTS", "a.example,,b.example")
    with pytest.raises(ValueError, match="allowed_hosts"):
        Settings()


def test_api_docs_are_offline_and_private_unless_a_setting_says_so(tmp_path: Path, database_url: str) -> None:
    with TestClient(_app(tmp_path, database_url), base_url=LOOPBACK) as c:
        assert c.get("/openapi.json").status_code == 401
        assert c.get("/openapi.json", headers={"Authorization": f"Bearer {ADMIN}"}).json()["info"]["title"]
        page = c.get("/docs")
        assert page.status_code == 200 and "cdn" not in page.text and "http" not in page.text.split("<body>")[1]
        assert "/docs-assets/swagger-ui-bundle.js" in page.text
        assert c.get("/redoc").status_code in (404, 405) or "swagger" not in c.get("/redoc").text
    with TestClient(_app(tmp_path, database_url, public_docs=True), base_url=LOOPBACK) as c:
        assert c.get("/openapi.json").status_code == 200


def test_a_revoked_token_is_refused_here_at_once_and_elsewhere_within_the_cache_time(
    tmp_path: Path, database_url: str
) -> None:
    ttl = 1.0
    here, elsewhere = _app(tmp_path, database_url, token_cache_seconds=ttl), _app(tmp_path, database_url)
    elsewhere.state.caller_cache.ttl = ttl
    with TestClient(here, base_url=LOOPBACK) as a, TestClient(elsewhere, base_url=LOOPBACK) as b:
        admin = {"Authorization": f"Bearer {ADMIN}"}
        run = a.post("/api/runs", headers=admin, json={"task": "point-reach", "steps": 100}).json()
        invite = a.post(f"/api/runs/{run['id']}/invites", headers=admin, json={"name": "Ada"}).json()
        teacher = {"Authorization": f"Bearer {invite['token']}"}
        assert a.get("/api/me", headers=teacher).status_code == 200
        assert b.get("/api/me", headers=teacher).status_code == 200  # now cached by the other process
        (tok,) = [t for t in a.get("/api/tokens", headers=admin).json() if t["user_id"] == invite["user_id"]]
        assert tok["run_ids"] == [run["id"]] and tok["revoked_at"] is None
        assert a.post(f"/api/tokens/{tok['id']}/revoke", headers=teacher).status_code == 403
        revoked = a.post(f"/api/tokens/{tok['id']}/revoke", headers=admin)
        assert revoked.status_code == 200 and revoked.json()["revoked_at"] is not None
        assert a.get("/api/me", headers=teacher).status_code == 401  # at once where it was revoked
        t0 = time.monotonic()
        while b.get("/api/me", headers=teacher).status_code == 200:
            assert time.monotonic() - t0 < ttl + 0.5, "the other API process kept accepting a revoked token"
            time.sleep(0.05)
        (admin_tok,) = [t for t in a.get("/api/tokens", headers=admin).json() if t["role"] == "admin"]
        last = a.post(f"/api/tokens/{admin_tok['id']}/revoke", headers=admin)
        assert last.status_code == 409 and "admin-token" in last.json()["detail"]


def test_withdrawn_invitations_hide_the_run_at_once(api: Any) -> None:
    rid, other = api.ids["run"], api.ids["other"]
    assert api.get(f"/api/runs/{rid}", "teacher").status_code == 200
    invited = {i["name"]: i for i in api.get(f"/api/runs/{rid}/invites").json()}
    # teacher2 teaches a second run too: withdrawn from one, it keeps its token for the other.
    t2 = invited["teacher2"]["user_id"]
    assert api.post(f"/api/runs/{other}/invites", json={"name": "x"}).status_code == 201
    with transaction(api.factory) as s:
        s.add(RunAccess(user_id=t2, run_id=other))
    assert api.client.delete(f"/api/runs/{rid}/invites/{t2}", headers=api.h("admin")).status_code == 204
    assert api.get(f"/api/runs/{rid}", "teacher2").status_code == 404
    assert api.get(f"/api/runs/{other}", "teacher2").status_code == 200
    # An invitation to this run alone: withdrawn, its token is revoked and refused.
    ada = invited["teacher"]["user_id"]
    assert api.client.delete(f"/api/runs/{rid}/invites/{ada}", headers=api.h("admin")).status_code == 204
    r = api.get("/api/me", "teacher")
    assert r.status_code == 401 and "revoked" in r.json()["detail"]
    # Both stay on the run's list, marked revoked, with their record.
    listed = {i["name"]: i for i in api.get(f"/api/runs/{rid}/invites").json()}
    assert listed["teacher"]["revoked_at"] and listed["teacher2"]["revoked_at"] and not listed["teacher"]["labels"]
    assert listed["oracle"]["revoked_at"] is None
    assert api.client.delete(f"/api/runs/{rid}/invites/{ada}", headers=api.h("admin")).status_code == 204


def test_control_characters_never_reach_the_database(api: Any, tmp_path: Path) -> None:
    r = api.post("/api/runs", json={"task": "point-reach", "name": "bad\u0000name"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "name"]
    r = api.post(f"/api/runs/{api.ids['run']}/invites", json={"name": "Ada\u0000"})
    assert r.status_code == 422
    from tests.service.test_demos_metrics_api import _npz

    r = api.post(f"/api/runs/{api.ids['run']}/demonstrations", "teacher",
                 files={"file": ("../x\u0000y\n.npz", _npz(tmp_path, 1))})  # fmt: skip
    name = r.json()[0]["name"]
    assert r.status_code == 201 and name.isprintable() and "/" not in name and name.endswith(".npz#0")


def test_a_run_not_evaluated_yet_has_no_clip_rather_than_a_404(api: Any) -> None:
    r = api.get(f"/api/runs/{api.ids['run']}/evaluation-clip", "teacher")
    assert r.status_code == 200 and r.json() is None


def test_an_id_of_thousands_of_digits_is_a_quiet_404_on_every_route(api: Any, caplog: Any) -> None:
    """Python refuses int() beyond 4,300 digits: such a path id used to be a 500, before
    authentication, with a traceback each time. Now no route matches it (404), with or without a
    token, and the reply does not echo it."""
    huge = "7" * 4400
    paths = {p: ops for p, ops in api.get("/openapi.json").json()["paths"].items() if "{" in p}
    assert len(paths) >= 15
    for template, ops in paths.items():
        path = re.sub(r"\{[a-z_]+\}", huge, template)
        for method in ops:
            for who in ("teacher", None):
                headers = api.h(who) if who else {}
                r = api.client.request(method.upper(), path, headers=headers)
                assert r.status_code == 404, (method, template, r.status_code)
                assert huge not in r.text and len(r.text) < 200
    assert not [rec for rec in caplog.records if rec.levelname == "ERROR"]
    # An id of 30 digits still reaches the route (and names nothing).
    assert api.get(f"/api/runs/{'9' * 30}", "teacher").status_code == 404


def test_the_admin_cannot_revoke_its_last_real_token_whatever_else_it_holds(api: Any) -> None:
    """A viewer's session token (a teacher of one run) and an expired token are no way back in:
    with only those beside it, the admin's one real token is not revoked (the fuzzer locked the
    admin out this way). The listing says what each token is."""
    from sqlalchemy import select

    from backend.service.auth import issue_token
    from storage.models import Token, User

    with transaction(api.factory) as s:
        admin = s.scalars(select(User).where(User.role == Role.ADMIN)).one()
        session_token = issue_token(s, admin, run_id=api.ids["run"], ttl_seconds=3600)
        issue_token(s, admin, ttl_seconds=-1)  # expired already
        real = s.scalars(select(Token.id).where(Token.user_id == admin.id, Token.run_id.is_(None),
                                                Token.expires_at.is_(None))).one()  # fmt: skip
    tokens = {t["id"]: t for t in api.get("/api/tokens").json()}
    scoped = [t for t in tokens.values() if t["run_scope"] == api.ids["run"]]
    assert len(scoped) == 1 and scoped[0]["acts_as"] == "teacher" and scoped[0]["role"] == "admin"
    assert scoped[0]["expires_at"] is not None
    assert tokens[real]["acts_as"] == "admin" and tokens[real]["run_scope"] is None
    r = api.post(f"/api/tokens/{real}/revoke")
    assert r.status_code == 409 and "admin-token" in r.json()["detail"]
    assert api.get("/api/me").status_code == 200
    # The session token itself may go.
    assert api.post(f"/api/tokens/{scoped[0]['id']}/revoke").status_code == 200
    viewer = api.client.get("/api/me", headers={"Authorization": f"Bearer {session_token}"})
    assert viewer.status_code == 401
