from __future__ import annotations

from typing import Any

import pytest

from tests.factories import RESPONSES

TINY = {"sac": {"hidden_sizes": [32, 32], "batch_size": 32}, "pretrain": {"random_steps": 50, "entropy_steps": 50}}


def test_create_list_get_and_control_a_run(api: Any) -> None:
    r = api.post("/api/runs", json={"task": "button-press", "steps": 5000, "alpha": 0.5, "prefs_per_round": 10,
                                    "query_interval": 2000, "demos": 2, "config": TINY})  # fmt: skip
    assert r.status_code == 201, r.text
    run = r.json()
    assert run["status"] == "queued" and run["task"] == "button-press"
    cfg = run["config"]
    assert cfg["ldre"]["alpha"] == 0.5 and cfg["feedback"]["prefs_per_round"] == 10 and cfg["demos"] == 2
    assert cfg["sac"]["hidden_sizes"] == [32, 32]
    # The learner starts with the two generated demonstrations: counted apart from uploads.
    assert (run["feedback"]["demonstrations_at_start"], run["feedback"]["demonstrations"]) == (2, 0)
    pebble = api.post("/api/runs", json={"task": "button-press", "method": "pebble", "demos": 2, "config": TINY})
    assert pebble.json()["feedback"]["demonstrations_at_start"] == 0  # PEBBLE reads no demonstrations
    rid = run["id"]
    assert rid in [x["id"] for x in api.get("/api/runs").json()["runs"]]
    assert run["actions"] == ["pause", "stop"]
    assert api.post(f"/api/runs/{rid}/pause").json()["status"] == "paused"
    assert api.post(f"/api/runs/{rid}/resume").json()["status"] == "queued"
    assert api.post(f"/api/runs/{rid}/stop").json()["status"] == "stopped"
    r = api.post(f"/api/runs/{rid}/resume")
    assert r.status_code == 409 and "stopped" in r.json()["detail"]
    assert api.get(f"/api/runs/{rid}").json()["status"] == "stopped"


def test_a_run_tells_its_teachers_what_better_means(api: Any) -> None:
    goals = {t["name"]: t["goal"] for t in api.get("/api/tasks").json()}
    assert "red button" in goals["button-press"] and all(goals.values())
    plain = api.post("/api/runs", json={"task": "button-press", "config": TINY}).json()
    assert plain["instructions"] == goals["button-press"]
    own = "Better is pressing the button with the gripper closed."
    r = api.post("/api/runs", json={"task": "button-press", "name": "closed grip", "instructions": f"  {own} "})
    assert r.status_code == 201 and r.json()["instructions"] == own and r.json()["name"] == "closed grip"
    # A teacher of the run reads them too.
    assert api.get(f"/api/runs/{api.ids['run']}", "teacher").json()["instructions"] == goals["point-reach"]


def test_a_run_without_a_seed_takes_one_whose_pretraining_is_ready(api: Any) -> None:
    from dataclasses import replace

    from backend.learner.config import RunConfig, from_dict, to_dict
    from backend.warm_start import warm
    from backend.worker.worker import run_config_for_worker

    body = {"task": "point-reach", "steps": 100, "config": TINY}
    first = api.post("/api/runs", json=body).json()["config"]["seed"]
    assert first == 0  # nothing is warm: the lowest seed no run of the task holds
    assert api.post("/api/runs", json=body).json()["config"]["seed"] == 1
    # A cache for seed 5 on this machine, as ailp pretrain or an idle worker leaves it.
    on_worker = {"task": "point-reach", **TINY}
    cfg = run_config_for_worker(to_dict(from_dict(RunConfig, on_worker)), api.client.app.state.settings)
    assert warm(replace(cfg, seed=5)) is not None
    assert api.post("/api/runs", json=body).json()["config"]["seed"] == 5
    assert api.post("/api/runs", json={**body, "seed": 3}).json()["config"]["seed"] == 3  # a fixed seed is kept
    assert api.post("/api/runs", json={**body, "seed": None}).json()["config"]["seed"] == 5  # taken, yet still warm
    schema = api.get("/api/methods").json()["common"]
    seed = next(x for x in schema if x["key"] == "seed")
    assert seed["default"] is None and "pre-training is ready" in seed["json_schema"]["description"]


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"task": "no-such-task"}, "task"),
        ({"task": "button-press", "method": "magic"}, "method"),
        ({"task": "button-press", "alpha": -1}, "alpha"),
        ({"task": "button-press", "config": {"ldre": {"margin": "wide"}}}, "config.ldre.margin"),
        ({"task": "button-press", "config": {"sac": {"nope": 1}}}, "config.sac.nope"),
        ({"task": "button-press", "config": {"demo_file": "/etc/passwd"}}, "config.demo_file"),
        ({"task": "button-press", "steps": 0}, "steps"),
        ({"task": "button-press", "colour": "red"}, "colour"),
        ({"task": "button-press", "seed": 3, "config": {"seed": 4}}, "config.seed"),
        ({"task": "button-press", "instructions": "x" * 501}, "instructions"),
        ({"task": "button-press", "instructions": "press\u0000it"}, "instructions"),
        ({"task": "button-press", "feedback_kind": "ranking", "clips_per_query": 7}, "clips_per_query"),
        ({"task": "button-press", "clips_per_query": 3}, "clips_per_query"),
        ({"task": "button-press", "feedback_kind": "vote"}, "feedback_kind"),
    ],
)
def test_bad_run_requests_name_the_field(api: Any, body: dict[str, Any], field: str) -> None:
    before = len(api.get("/api/runs").json()["runs"])
    r = api.post("/api/runs", json=body)
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["loc"] == ["body", *field.split(".")], err
    assert len(api.get("/api/runs").json()["runs"]) == before  # nothing half-written


@pytest.mark.parametrize("kind", ["ranking", "rating"])
def test_a_run_of_k_clips_is_asked_as_configured(api: Any, kind: str) -> None:
    body = {"task": "point-reach", "feedback_kind": kind, "clips_per_query": 3}
    r = api.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["config"]["feedback"] | {"kind": kind, "clips_per_query": 3} == r.json()["config"]["feedback"]
    offered = {s["key"]: s["json_schema"] for s in api.get("/api/methods").json()["common"]}
    assert set(offered["feedback_kind"]["enum"]) == {"preference", "ranking", "rating"}
    assert offered["clips_per_query"]["maximum"] == 6


def test_unknown_ids_are_404(api: Any) -> None:
    for path in ("/api/runs/9999", "/api/queries/9999", "/api/runs/9999/metrics"):
        r = api.get(path)
        assert r.status_code == 404 and "9999" in r.json()["detail"]
    assert api.post("/api/runs/9999/pause").status_code == 404


def test_the_invited_list_says_how_each_teacher_labels(api: Any) -> None:
    rid = api.ids["run"]
    for label, ms in (("left", 1000), ("skip", 3000), ("equal", 2000)):
        q = api.get("/api/queries/next", "teacher", params={"run_id": rid}).json()["query"]
        assert (
            api.post(
                f"/api/queries/{q['id']}/answer", "teacher", json={"response": RESPONSES[label], "time_taken_ms": ms}
            ).status_code
            == 200
        )
    assert api.post("/api/queries/undo", "teacher", json={}).status_code == 200  # the "equal" is taken back
    invited = {i["name"]: i for i in api.get(f"/api/runs/{rid}/invites").json()}
    ada = invited["teacher"]
    assert (ada["labels"], ada["median_seconds"], ada["skip_rate"], ada["equal_rate"]) == (2, 2.0, 0.5, 0.0)
    quiet = invited["teacher2"]
    assert (quiet["labels"], quiet["median_seconds"], quiet["skip_rate"]) == (0, None, None)
    assert api.get(f"/api/runs/{rid}/invites", "teacher").status_code == 403


def test_the_runs_list_pages_newest_first_with_each_runs_counts(api: Any) -> None:
    from storage.db import transaction
    from tests import factories as f

    with transaction(api.factory) as s:
        admin = s.get(f.User, s.get(f.Run, api.ids["run"]).owner_id)  # type: ignore[union-attr]
        made = [f.run(s, admin).id for _ in range(5)]
    q = api.get("/api/queries/next", "teacher", params={"run_id": api.ids["run"]}).json()["query"]
    api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": RESPONSES["left"]})
    seen, before, pages = [], None, 0
    while True:
        params = {"limit": 3} | ({"before": before} if before else {})
        page = api.get("/api/runs", params=params).json()
        assert len(page["runs"]) <= 3
        seen += page["runs"]
        pages += 1
        before = page["next_before"]
        if before is None:
            break
    ids = [r["id"] for r in seen]
    assert ids == sorted(ids, reverse=True) and set(made) <= set(ids) and len(ids) == len(set(ids)) == 7
    assert pages == 3
    # Counted in one grouped query per table, the same as the run's own page counts them.
    listed = next(r for r in seen if r["id"] == api.ids["run"])["feedback"]
    assert listed == api.get(f"/api/runs/{api.ids['run']}").json()["feedback"]
    assert listed["labels"] == {"first": 1} and listed["queries_answered"] == 1
    # A teacher pages through the runs it is invited to only.
    assert [r["id"] for r in api.get("/api/runs", "teacher", params={"limit": 1}).json()["runs"]] == [api.ids["run"]]
    for bad in ("0", "201", "1.5", "x"):
        r = api.get("/api/runs", params={"limit": bad})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "limit"], (bad, r.text)
    r = api.get("/api/runs", params={"before": "9" * 31})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "before"]


def test_concurrent_creations_without_a_seed_choose_distinct_seeds(api: Any) -> None:
    from concurrent.futures import ThreadPoolExecutor

    body = {"task": "point-reach", "config": TINY}
    with ThreadPoolExecutor(16) as pool:
        made = list(pool.map(lambda _: api.post("/api/runs", json=body), range(48)))
    assert all(r.status_code == 201 for r in made), [r.text for r in made if r.status_code != 201][:1]
    seeds = [r.json()["config"]["seed"] for r in made]
    assert len(set(seeds)) == len(seeds), sorted(seeds)
