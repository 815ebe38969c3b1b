from __future__ import annotations

import re
from typing import Any

import anyio
import anyio.to_thread
import pytest
from sqlalchemy import event, select

from storage.models import LabelRecord
from tests.factories import EQUAL, FIRST, SECOND


def test_label_flow_idempotent_answers_conflicts_and_undo(api: Any) -> None:
    nxt = api.get("/api/queries/next", "teacher").json()
    q = nxt["query"]
    assert q["run_id"] == api.ids["run"] and nxt["queue"]["ready"] == 2
    # The other teacher gets a different pair.
    q2 = api.get("/api/queries/next", "teacher2").json()["query"]
    assert q2["id"] != q["id"]
    # Prefetch: a second pair while holding the first.
    q3 = api.get("/api/queries/next", "teacher", params={"exclude": [q["id"]]}).json()["query"]
    assert q3["id"] not in (q["id"], q2["id"])

    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": FIRST, "time_taken_ms": 1500})
    assert r.status_code == 200 and r.json()["response"] == FIRST and r.json()["used"] is False
    assert q["kind"] == "preference" and len(q["clips"]) == 2
    again = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": FIRST, "time_taken_ms": 1500})
    assert again.status_code == 200 and again.json()["id"] == r.json()["id"]
    r = api.post(f"/api/queries/{q2['id']}/answer", "teacher", json={"response": SECOND})
    assert r.status_code == 409 and "do not hold" in r.json()["detail"]
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": {"kind": "preference", "choice": "up"}})
    assert r.status_code == 422 and "choice" in r.text
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"label": "left"})
    assert r.status_code == 422 and "response" in r.text
    # Well-formed, but not an answer to a pair: named, and nothing stored.
    wrong = {"kind": "ranking", "order": [[1], [0]]}
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": wrong})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "response", "kind"]

    back = api.post("/api/queries/undo", "teacher", json={})
    assert back.status_code == 200 and back.json()["id"] == q["id"]
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": EQUAL})
    assert r.status_code == 200
    with api.factory() as s:
        rows = s.execute(select(LabelRecord.response, LabelRecord.retracted_at, LabelRecord.time_taken_ms)).all()
    assert [(lab, ret is None, t) for lab, ret, t in rows] == [(FIRST, False, 1500), (EQUAL, True, None)]
    counts = api.get(f"/api/runs/{api.ids['run']}").json()["feedback"]
    assert counts["labels"] == {"equal": 1} and counts["queries_answered"] == 1


def test_the_label_counts_are_the_servers(api: Any) -> None:
    run = api.ids["run"]
    nxt = api.get("/api/queries/next", "teacher", params={"run_id": run}).json()
    size = nxt["progress"]["round_size"]
    assert nxt["progress"] == {"labels": 0, "round": 0, "round_answered": 0, "round_size": size} and size >= 2
    q = nxt["query"]
    assert api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": FIRST}).status_code == 200
    mine = api.get("/api/queries/progress", "teacher", params={"run_id": run}).json()
    assert (mine["labels"], mine["round_answered"]) == (1, 1)
    # Another teacher sees the round's progress, and only their own label count.
    theirs = api.get("/api/queries/progress", "teacher2", params={"run_id": run}).json()
    assert (theirs["labels"], theirs["round_answered"]) == (0, 1)
    assert api.post("/api/queries/undo", "teacher", json={"run_id": run}).status_code == 200
    after = api.get("/api/queries/progress", "teacher", params={"run_id": run}).json()
    assert (after["labels"], after["round_answered"]) == (0, 0)
    # A run the caller cannot see is a 404 naming it, as everywhere else.
    r = api.get("/api/queries/progress", "outsider", params={"run_id": run})
    assert r.status_code == 404 and str(run) in r.json()["detail"]
    assert api.get("/api/queries/progress", "teacher", params={"run_id": "x"}).status_code == 422


def test_clips_are_signed_and_support_range_requests(api: Any, point_clip: Any) -> None:
    q = api.get("/api/queries/next", "teacher").json()["query"]
    url = q["clips"][0]["url"]
    whole = api.client.get(url)  # no bearer header: the signature is the credential
    assert whole.status_code == 200 and whole.headers["content-type"] == "video/mp4"
    assert whole.content == point_clip.read_bytes()
    part = api.client.get(url, headers={"Range": "bytes=10-29"})
    assert part.status_code == 206 and part.content == whole.content[10:30]
    assert part.headers["content-range"] == f"bytes 10-29/{len(whole.content)}"
    tid = q["clips"][0]["trajectory_id"]
    assert api.client.get(f"/api/clips/{tid}").status_code == 401
    assert api.client.get(f"/api/clips/{tid}", params={"expires": 9999999999, "sig": "0" * 32}).status_code == 401
    assert api.get(f"/api/clips/{tid}", "teacher").status_code == 200
    assert api.get(f"/api/clips/{tid}", "outsider").status_code == 404
    # The signature covers the token it was issued to: another token's id does not fit it.
    other = re.sub(r"tok=(\d+)", lambda m: f"tok={int(m.group(1)) + 1}", url)
    assert other != url and api.client.get(other).status_code == 401


def test_a_signed_clip_url_ends_with_its_token(api: Any) -> None:
    """A URL issued before its token's revocation played on for its hour; now it stops at once."""
    q = api.get("/api/queries/next", "teacher").json()["query"]
    url = q["clips"][0]["url"]
    assert api.client.get(url).status_code == 200
    (tok,) = [t for t in api.get("/api/tokens").json() if t["user_name"] == "teacher" and t["revoked_at"] is None]
    assert f"tok={tok['id']}&" in url
    assert api.post(f"/api/tokens/{tok['id']}/revoke").status_code == 200
    assert api.client.get(url).status_code == 401
    assert api.client.get(url, headers={"Range": "bytes=0-9"}).status_code == 401


def test_openapi_documents_every_resource(api: Any) -> None:
    paths = api.get("/openapi.json").json()["paths"]
    for p in ("/api/runs", "/api/runs/{run_id}", "/api/queries/next", "/api/queries/{query_id}/answer",
              "/api/queries/undo", "/api/clips/{trajectory_id}", "/api/runs/{run_id}/demonstrations",
              "/api/demonstrations/{demo_id}", "/api/runs/{run_id}/metrics", "/api/runs/{run_id}/events"):  # fmt: skip
        assert p in paths, p


def test_leaving_the_label_page_releases_the_callers_pairs(api: Any) -> None:
    run = api.ids["run"]
    shown = api.get("/api/queries/next", "teacher", params={"run_id": run}).json()["query"]
    prefetched = api.get("/api/queries/next", "teacher", params={"run_id": run, "exclude": [shown["id"]]}).json()
    held = [shown["id"], prefetched["query"]["id"]]
    other = api.get("/api/queries/next", "teacher2", params={"run_id": run}).json()["query"]
    assert other["id"] not in held
    # teacher2's pair is not the caller's to release, whatever ids the body names.
    r = api.post("/api/queries/release", "teacher", json={"run_id": run, "query_ids": [*held, other["id"]]})
    assert r.status_code == 200 and r.json() == {"released": 2}
    again = api.get("/api/queries/next", "teacher2", params={"run_id": run, "exclude": [other["id"]]}).json()
    assert again["query"]["id"] == max(held)  # the highest priority pair is back in the queue
    assert api.post("/api/queries/release", "teacher", json={}).json() == {"released": 0}
    bad = api.post("/api/queries/release", "teacher", json={"query_ids": ["x"]})
    assert bad.status_code == 422 and "query_ids" in bad.text
    assert api.post("/api/queries/release", "outsider", json={"run_id": run}).status_code == 404


def test_rankings_and_ratings_of_k_clips_are_stored_as_given(api: Any, point_clip: Any) -> None:
    """Every response kind from the UI's JSON through the API to the stored row and the learner's
    comparisons: one round trip per kind."""
    from backend.learner.expansion import expand
    from backend.learner.feedback import response_from_json
    from storage.db import transaction
    from tests import factories as f

    with transaction(api.factory) as s:
        run = s.get(f.Run, api.ids["run"])
        assert run is not None
        ranked = f.query(s, api.artifacts, run, 10, priority=100, clip=point_clip, clips=3, kind="ranking")
        rated = f.query(s, api.artifacts, run, 11, priority=99, clip=point_clip, clips=4, kind="rating")
        ids = {ranked.id: [i.trajectory_id for i in ranked.items], rated.id: [i.trajectory_id for i in rated.items]}
    q = api.get("/api/queries/next", "teacher").json()["query"]
    assert (q["id"], q["kind"], len(q["clips"])) == (ranked.id, "ranking", 3)
    bad = {"kind": "ranking", "order": [[0], [0, 1]]}
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": bad})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "response", "order"]
    ranking = {"kind": "ranking", "order": [[2], [0, 1]]}
    assert api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": ranking}).status_code == 200
    q = api.get("/api/queries/next", "teacher").json()["query"]
    assert (q["id"], q["kind"], len(q["clips"])) == (rated.id, "rating", 4) and len(q["rating_scale"]) == 5
    r = api.post(
        f"/api/queries/{q['id']}/answer", "teacher", json={"response": {"kind": "rating", "scores": [1, 2, 3]}}
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "response", "scores"]
    rating = {"kind": "rating", "scores": [5, 1, 3, 3]}
    assert api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": rating}).status_code == 200
    with api.factory() as s:
        stored = dict(s.execute(select(LabelRecord.query_id, LabelRecord.response)).all())
    assert stored == {ranked.id: ranking, rated.id: rating}
    a, b, c = ids[ranked.id]
    comparisons = {(x.first, x.second, x.target) for x in expand(response_from_json(stored[ranked.id]), ids[ranked.id])}
    assert comparisons == {(a, b, 0.5), (a, c, 0.0), (b, c, 0.0)}
    assert len(expand(response_from_json(stored[rated.id]), ids[rated.id])) == 6
    counts = api.get(f"/api/runs/{api.ids['run']}").json()["feedback"]["labels"]
    assert counts == {"ranking": 1, "rating": 1}


def test_the_http_oracle_answers_every_kind_by_the_true_returns(api: Any, point_clip: Any) -> None:
    """``ailp oracle``'s teacher over this API: pairs, a ranking of 3 and a rating of 4, each
    answered as its query asks, the ranking in the order of the clips' true returns."""
    from backend.learner.config import FeedbackKind
    from backend.learner.feedback import RankingResponse, check_response, response_from_json
    from backend.teachers import make_teacher
    from backend.teachers.http_teacher import HttpTeacher
    from storage.db import transaction
    from storage.models import QueryRecord, TrajectoryRecord
    from tests import factories as f

    with transaction(api.factory) as s:
        run = s.get(f.Run, api.ids["run"])
        assert run is not None
        f.query(s, api.artifacts, run, 10, priority=100, clip=point_clip, clips=3, kind="ranking")
        f.query(s, api.artifacts, run, 11, priority=99, clip=point_clip, clips=4, kind="rating")
    for preset in ("oracle", "myopic"):  # the myopic one reads the per-step rewards of every clip
        teacher = HttpTeacher("http://testserver", api.tokens["oracle"], make_teacher(preset, 0), api.ids["run"])
        teacher.client.close()
        teacher.client = api.client
        api.client.headers["Authorization"] = f"Bearer {api.tokens['oracle']}"
        while teacher.step():
            pass
        assert teacher.stats.answered == 5 and teacher.stats.conflicts == 0
        with api.factory() as s:
            rows = s.execute(
                select(LabelRecord.query_id, LabelRecord.response).where(LabelRecord.retracted_at.is_(None))
            ).all()
            assert len(rows) == 5
            for query_id, value in rows:
                q = s.get(QueryRecord, query_id)
                assert q is not None
                response = response_from_json(value)
                check_response(response, FeedbackKind(q.kind), len(q.items))
                if isinstance(response, RankingResponse) and preset == "oracle":
                    returns = [s.get(TrajectoryRecord, i.trajectory_id).true_return for i in q.items]  # type: ignore[union-attr]
                    order = [p for tier in response.order for p in tier]
                    assert [returns[p] for p in order] == sorted(returns, reverse=True)
            # Hand the queries back for the next preset.
            s.query(LabelRecord).delete()
            s.execute(QueryRecord.__table__.update().values(status="pending", leased_to=None, answered_at=None))
            s.commit()


def test_clip_urls_never_take_their_host_from_the_request(api: Any) -> None:
    """A forged Host header got a validly signed URL on a foreign host; now a foreign host is
    refused outright, and every clip URL is a path on this API that plays from here."""
    assert api.client.get("/api/queries/next", headers={**api.h("teacher"), "Host": "evil.example"}).status_code == 400
    headers = {**api.h("teacher"), "Host": "localhost:8000"}
    q = api.client.get("/api/queries/next", headers=headers).json()["query"]
    for clip in q["clips"]:
        assert clip["url"].startswith("/api/clips/") and "evil" not in clip["url"]
        assert api.client.get(clip["url"]).status_code == 200


def test_an_answer_and_the_next_pair_take_nine_statements(api: Any) -> None:
    """What a teacher's client asks after every answer: each statement costs the app and a
    round trip to the database, and 20 teachers' p99 is what they add up to
    (bench/api_latency.py). It took 17 before the lease became one compare-and-set, 11 before
    the next pair's clips were read with their trajectories in one statement, and 10 before the
    queue and the teacher's progress were read in one."""
    engine = api.factory.kw["bind"]
    q = api.get("/api/queries/next", "teacher").json()["query"]
    statements: list[str] = []

    def count(_conn: Any, _cursor: Any, statement: str, *_rest: Any) -> None:
        statements.append(statement)

    event.listen(engine, "before_cursor_execute", count)
    try:
        r = api.post(f"/api/queries/{q['id']}/answer-and-next", "teacher", json={"response": FIRST})
    finally:
        event.remove(engine, "before_cursor_execute", count)
    assert r.status_code == 200 and r.json()["next"]["query"]["id"] != q["id"]
    sql = [s for s in statements if not s.startswith("BEGIN")]
    assert len(sql) <= 9, "\n".join(sql)


@pytest.mark.parametrize("path", ["answer", "answer-and-next"])
def test_an_answer_and_the_next_pair_take_one_trip_to_the_thread_pool_each(
    api: Any, path: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every call of every answer does its work and its commit in one trip to the thread pool:
    under 20 teachers' load each trip is a wait for a worker thread and for the interpreter
    lock, and a plain endpoint made two (its body, then the session's commit)."""
    api.get("/api/queries/progress", "teacher")  # the teacher's token is cached from here on
    q = api.get("/api/queries/next", "teacher").json()["query"]
    trips: list[str] = []
    real = anyio.to_thread.run_sync

    async def counted(func: Any, *args: Any, **kwargs: Any) -> Any:
        trips.append(getattr(func, "__qualname__", repr(func)))
        return await real(func, *args, **kwargs)

    monkeypatch.setattr(anyio.to_thread, "run_sync", counted)
    r = api.post(f"/api/queries/{q['id']}/{path}", "teacher", json={"response": FIRST})
    assert r.status_code == 200, r.text
    nxt = api.get("/api/queries/next", "teacher")
    assert nxt.status_code == 200 and nxt.json()["query"] is not None
    assert len(trips) == 2, trips  # the answer's one, the next pair's one
