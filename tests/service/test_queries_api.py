from __future__ import annotations

from typing import Any

from sqlalchemy import select

from storage.models import LabelRecord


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

    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"label": "left", "time_taken_ms": 1500})
    assert r.status_code == 200 and r.json()["label"] == "left" and r.json()["used"] is False
    again = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"label": "left", "time_taken_ms": 1500})
    assert again.status_code == 200 and again.json()["id"] == r.json()["id"]
    r = api.post(f"/api/queries/{q2['id']}/answer", "teacher", json={"label": "right"})
    assert r.status_code == 409 and "do not hold" in r.json()["detail"]
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"label": "sideways"})
    assert r.status_code == 422 and "label" in r.text

    back = api.post("/api/queries/undo", "teacher", json={})
    assert back.status_code == 200 and back.json()["id"] == q["id"]
    r = api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"label": "equal"})
    assert r.status_code == 200
    with api.factory() as s:
        rows = s.execute(select(LabelRecord.label, LabelRecord.retracted_at, LabelRecord.time_taken_ms)).all()
    assert [(lab, ret is None, t) for lab, ret, t in rows] == [("first", False, 1500), ("equal", True, None)]
    counts = api.get(f"/api/runs/{api.ids['run']}").json()["feedback"]
    assert counts["labels"] == {"equal": 1} and counts["queries_answered"] == 1


def test_the_label_counts_are_the_servers(api: Any) -> None:
    run = api.ids["run"]
    nxt = api.get("/api/queries/next", "teacher", params={"run_id": run}).json()
    size = nxt["progress"]["round_size"]
    assert nxt["progress"] == {"labels": 0, "round": 0, "round_answered": 0, "round_size": size} and size >= 2
    q = nxt["query"]
    assert api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"label": "left"}).status_code == 200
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
    url = q["left"]["url"]
    whole = api.client.get(url)  # no bearer header: the signature is the credential
    assert whole.status_code == 200 and whole.headers["content-type"] == "video/mp4"
    assert whole.content == point_clip.read_bytes()
    part = api.client.get(url, headers={"Range": "bytes=10-29"})
    assert part.status_code == 206 and part.content == whole.content[10:30]
    assert part.headers["content-range"] == f"bytes 10-29/{len(whole.content)}"
    tid = q["left"]["trajectory_id"]
    assert api.client.get(f"/api/clips/{tid}").status_code == 401
    assert api.client.get(f"/api/clips/{tid}", params={"expires": 9999999999, "sig": "0" * 32}).status_code == 401
    assert api.get(f"/api/clips/{tid}", "teacher").status_code == 200
    assert api.get(f"/api/clips/{tid}", "outsider").status_code == 404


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
