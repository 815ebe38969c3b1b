"""Study mode: a run's teachers see no true return, reward or success of anything (metrics,
events, the run's settings and last success, evaluation clips); its admin and an oracle do."""

from __future__ import annotations

from typing import Any

import pytest

from storage.db import transaction
from storage.events import add_event
from storage.models import MetricRecord, Run, TrajectoryKind
from tests import factories as f


def _fill(api: Any, point_clip: Any, study: bool) -> int:
    rid = api.ids["run"]
    with transaction(api.factory) as s:
        run = s.get(Run, rid)
        assert run is not None
        run.config = {**run.config, "feedback": {"study_mode": study}}
        run.last_success = 0.8
        for name, value in (
            ("eval/success", 0.8),
            ("eval/return", 120.0),
            ("train/episode_success", 1.0),
            ("feedback/gold_accuracy", 0.9),
            ("train/critic_loss", 0.5),
            ("feedback/labels", 3.0),
        ):
            s.add(MetricRecord(run_id=rid, name=name, env_steps=1000, step=100, value=value))  # fmt: skip
        ev = f.trajectory(s, api.artifacts, run, 7, point_clip)
        ev.kind, ev.env_steps = TrajectoryKind.EVALUATION, 1000
        add_event(s, rid, "evaluation", {"step": 100, "env_steps": 1000, "eval/success": 0.8})
        add_event(s, rid, "progress", {"env_steps": 1000, "last_success": 0.8, "labels": 3})
    return rid


def _seen(api: Any, who: str, rid: int) -> dict[str, Any]:
    metrics = api.get(f"/api/runs/{rid}/metrics", who).json()["series"]
    run = api.get(f"/api/runs/{rid}", who).json()
    listed = {r["id"]: r for r in api.get("/api/runs", who).json()["runs"]}[rid]
    clip = api.get(f"/api/runs/{rid}/evaluation-clip", who).json()
    with api.client.stream("GET", f"/api/runs/{rid}/events?after=0&timeout=1.5", headers=api.h(who)) as r:
        events = "".join(r.iter_text())
    return {"series": set(metrics), "run": run, "listed": listed, "clip": clip, "events": events}


@pytest.mark.parametrize("study", [True, False])
def test_a_study_hides_the_true_figures_from_its_teachers_only(api: Any, point_clip: Any, study: bool) -> None:
    rid = _fill(api, point_clip, study)
    teacher, admin, oracle = (_seen(api, who, rid) for who in ("teacher", "admin", "oracle"))
    truth = {"eval/success", "eval/return", "train/episode_success", "feedback/gold_accuracy"}
    for seen in (admin, oracle):  # the admin sees all, and so does the simulated teacher
        assert truth <= seen["series"] and seen["run"]["last_success"] == 0.8 and seen["clip"]["success"] is not None
        assert "event: evaluation" in seen["events"] and '"last_success": 0.8' in seen["events"]
    if not study:
        assert truth <= teacher["series"] and teacher["run"]["config"] is not None
        assert teacher["run"]["last_success"] == 0.8 and "event: evaluation" in teacher["events"]
        return
    assert not truth & teacher["series"] and {"train/critic_loss", "feedback/labels"} <= teacher["series"]
    assert teacher["run"]["config"] is None and teacher["run"]["last_success"] is None
    assert teacher["listed"]["last_success"] is None
    assert teacher["clip"]["success"] is None and teacher["clip"]["url"]
    assert "event: evaluation" not in teacher["events"] and "last_success" not in teacher["events"]
    assert "event: progress" in teacher["events"] and '"labels": 3' in teacher["events"]
    assert admin["run"]["config"]["feedback"]["study_mode"] is True
