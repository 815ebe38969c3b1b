from __future__ import annotations

from typing import Any

import pytest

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
    rid = run["id"]
    assert rid in [x["id"] for x in api.get("/api/runs").json()]
    assert run["actions"] == ["pause", "stop"]
    assert api.post(f"/api/runs/{rid}/pause").json()["status"] == "paused"
    assert api.post(f"/api/runs/{rid}/resume").json()["status"] == "queued"
    assert api.post(f"/api/runs/{rid}/stop").json()["status"] == "stopped"
    r = api.post(f"/api/runs/{rid}/resume")
    assert r.status_code == 409 and "stopped" in r.json()["detail"]
    assert api.get(f"/api/runs/{rid}").json()["status"] == "stopped"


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
    ],
)
def test_bad_run_requests_name_the_field(api: Any, body: dict[str, Any], field: str) -> None:
    before = len(api.get("/api/runs").json())
    r = api.post("/api/runs", json=body)
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["loc"] == ["body", *field.split(".")], err
    assert len(api.get("/api/runs").json()) == before  # nothing half-written


def test_unknown_ids_are_404(api: Any) -> None:
    for path in ("/api/runs/9999", "/api/queries/9999", "/api/runs/9999/metrics"):
        r = api.get(path)
        assert r.status_code == 404 and "9999" in r.json()["detail"]
    assert api.post("/api/runs/9999/pause").status_code == 404
