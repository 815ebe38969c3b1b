"""Each role is refused what it may not do."""

from __future__ import annotations

from typing import Any

from tests.factories import FIRST


def test_health_is_open_everything_else_needs_a_token(api: Any) -> None:
    c = api.client
    assert c.get("/api/health").json() == {"status": "ok"}
    for path in ("/api/runs", "/api/me", "/api/queries/next", f"/api/runs/{api.ids['run']}/metrics"):
        r = c.get(path)
        assert r.status_code == 401, path
    r = c.get("/api/runs", headers={"Authorization": "Bearer ailp_wrong"})
    assert r.status_code == 401 and "invalid" in r.json()["detail"]


def test_teachers_cannot_administer(api: Any) -> None:
    rid = api.ids["run"]
    assert api.post("/api/runs", "teacher", json={"task": "point-reach"}).status_code == 403
    for action in ("pause", "resume", "stop"):
        assert api.post(f"/api/runs/{rid}/{action}", "teacher").status_code == 403
    r = api.post(f"/api/runs/{rid}/invites", "oracle", json={"name": "x"})
    assert r.status_code == 403


def test_teachers_see_only_their_runs(api: Any) -> None:
    rid, other = api.ids["run"], api.ids["other"]
    assert [r["id"] for r in api.get("/api/runs", "teacher").json()["runs"]] == [rid]
    assert api.get(f"/api/runs/{other}", "teacher").status_code == 404
    assert api.get("/api/me", "teacher").json()["run_ids"] == [rid]
    # The outsider was invited to the other run only, which has no pairs.
    assert api.get("/api/queries/next", "outsider").json()["query"] is None
    q = api.get("/api/queries/next", "teacher").json()["query"]
    assert api.get(f"/api/queries/{q['id']}", "outsider").status_code == 404
    r = api.post(f"/api/queries/{q['id']}/answer", "outsider", json={"response": FIRST})
    assert r.status_code == 404


def test_only_oracle_tokens_read_true_returns(api: Any) -> None:
    q = api.get("/api/queries/next", "teacher").json()["query"]
    assert q["clips"][0]["true_return"] is None and q["clips"][1]["success"] is None
    q = api.get("/api/queries/next", "oracle").json()["query"]
    assert isinstance(q["clips"][0]["true_return"], float) and isinstance(q["clips"][1]["success"], bool)
    q = api.get(f"/api/queries/{q['id']}", "admin").json()
    assert q["clips"][0]["true_return"] is None


def test_invited_tokens_work_and_are_stored_hashed(api: Any) -> None:
    r = api.post(f"/api/runs/{api.ids['run']}/invites", json={"name": "Ada", "role": "teacher"})
    assert r.status_code == 201
    token = r.json()["token"]
    me = api.client.get("/api/me", headers={"Authorization": f"Bearer {token}"}).json()
    assert me["name"] == "Ada" and me["role"] == "teacher"
    from sqlalchemy import select

    from storage.models import Token

    with api.factory() as s:
        stored = s.scalars(select(Token.token_hash)).all()
    assert token not in stored and all(len(h) == 64 for h in stored)


def test_only_oracle_tokens_read_per_step_rewards(api: Any) -> None:
    q = api.get("/api/queries/next", "oracle").json()["query"]
    r = api.get(f"/api/queries/{q['id']}/rewards", "oracle")
    assert r.status_code == 200
    body = r.json()
    assert len(body["clips"]) == 2 and len(body["clips"][0]) == 40
    assert abs(sum(body["clips"][0]) - q["clips"][0]["true_return"]) < 1e-6
    for who in ("teacher", "admin"):
        r = api.get(f"/api/queries/{q['id']}/rewards", who)
        assert r.status_code == 403 and "oracle" in r.json()["detail"]
