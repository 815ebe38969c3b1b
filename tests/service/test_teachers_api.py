"""The Teachers card's API: each teacher's gold score, and the admin's answers to the gold gate
(release, drop) with their refusals."""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy import select

from storage.db import transaction
from storage.models import QueryRecord, TrajectoryRecord, User
from storage.teachers import hold_teachers
from tests import factories as f


def _uid(api: Any, name: str) -> int:
    with api.factory() as s:
        return int(s.scalars(select(User.id).where(User.name == name)).one())


def test_gold_scores_holds_release_and_drop(api: Any) -> None:
    rid = api.ids["run"]
    with transaction(api.factory) as s:  # the fixture's three pairs are gold; their returns known
        for q in s.scalars(select(QueryRecord).where(QueryRecord.run_id == rid)):
            q.gold = True
    right = {}
    for _ in range(3):
        q = api.get(f"/api/queries/next?run_id={rid}", "teacher").json()["query"]
        assert "gold" not in q  # a teacher cannot tell a gold query apart
        with api.factory() as s:
            rec = s.get(QueryRecord, q["id"])
            r = [s.get(TrajectoryRecord, i.trajectory_id).true_return for i in rec.items]  # type: ignore[union-attr]
        wrong = q["id"] == min(right, default=q["id"])  # the first answer is wrong, the others right
        first = (r[0] > r[1]) != wrong
        right[q["id"]] = not wrong
        body = {"response": f.FIRST if first else f.SECOND, "time_taken_ms": 900}
        assert api.post(f"/api/queries/{q['id']}/answer", "teacher", json=body).status_code == 200
    card = {t["name"]: t for t in api.get(f"/api/runs/{rid}/invites").json()}["teacher"]
    assert card["gold"]["answered"] == 3 and card["gold"]["accuracy"]["value"] == 2 / 3
    assert card["gold"]["accuracy"]["low"] < 2 / 3 < card["gold"]["accuracy"]["high"]
    assert card["held_at"] is None and card["held_labels"] == 0

    uid = _uid(api, "teacher")
    release = f"/api/runs/{rid}/invites/{uid}/release"
    drop = f"/api/runs/{rid}/invites/{uid}/drop-held"
    assert api.post(release).status_code == 409  # not held
    with transaction(api.factory) as s:
        assert hold_teachers(s, rid, [uid]) == [uid]
    card = {t["name"]: t for t in api.get(f"/api/runs/{rid}/invites").json()}["teacher"]
    assert card["held_at"] is not None and card["held_labels"] == 3
    assert api.post(release, "teacher").status_code == 403 and api.post(drop, "oracle").status_code == 403
    assert api.post(f"/api/runs/{rid}/invites/{_uid(api, 'outsider')}/release").status_code == 404
    assert api.post(f"/api/runs/{rid}/invites/999999/drop-held").status_code == 404
    r = api.post(drop)
    assert r.status_code == 200 and r.json() == {"user_id": uid, "labels": 3}
    assert api.post(drop).json()["labels"] == 0  # nothing left waiting; the hold stays
    r = api.post(release)
    assert r.status_code == 200 and r.json()["labels"] == 0
    card = {t["name"]: t for t in api.get(f"/api/runs/{rid}/invites").json()}["teacher"]
    assert card["hold_released_at"] is not None and card["held_labels"] == 0
    assert api.post(release).status_code == 409  # released once; the gate no longer applies


def test_why_a_query_was_asked_is_for_admins_and_for_teachers_only_where_the_run_shows_it(api: Any) -> None:
    from backend.learner.explanation import QueryExplanation, explanation_to_json
    from storage.models import Run

    rid = api.ids["run"]
    why = QueryExplanation(rewards=((0.1, 0.2), (0.3, -0.1)), spread=None, p_first=0.62, order=(0, 1),
                           selection="entropy", score=0.66)  # fmt: skip
    with transaction(api.factory) as s:
        for q in s.scalars(select(QueryRecord).where(QueryRecord.run_id == rid)):
            q.explanation = explanation_to_json(why)
    seen = api.get(f"/api/queries/next?run_id={rid}", "teacher").json()["query"]
    assert seen["explanation"] is None  # the learner's guess can bias a teacher: off by default
    admin = api.get(f"/api/queries/next?run_id={rid}").json()["query"]
    assert admin["explanation"] == {"rewards": [[0.1, 0.2], [0.3, -0.1]], "spread": None, "p_first": 0.62,
                                    "order": [0, 1], "selection": "entropy", "score": 0.66}  # fmt: skip
    with transaction(api.factory) as s:
        run = s.get(Run, rid)
        assert run is not None
        run.config = {**run.config, "feedback": {"show_prediction": True}}
    shown = api.get(f"/api/queries/next?run_id={rid}", "teacher2").json()["query"]
    assert shown["explanation"]["p_first"] == 0.62


def test_the_teachers_report_counts_the_labels_the_learner_trains_on(api: Any) -> None:
    from storage.models import LabelRecord, Run

    rid = api.ids["run"]
    with transaction(api.factory) as s:
        first = s.scalars(select(QueryRecord).where(QueryRecord.run_id == rid).order_by(QueryRecord.id)).first()
        assert first is not None
        first.gold = True
    answers = iter([f.FIRST, f.CANT_TELL, f.SECOND])
    for _ in range(3):
        q = api.get(f"/api/queries/next?run_id={rid}", "teacher").json()["query"]
        body = {"response": next(answers), "time_taken_ms": 1500}
        assert api.post(f"/api/queries/{q['id']}/answer", "teacher", json=body).status_code == 200

    def row(name: str = "teacher") -> dict[str, Any]:
        r = api.get(f"/api/runs/{rid}/teachers/report")
        assert r.status_code == 200
        report = r.json()
        assert report["run_id"] == rid and report["feedback_kind"] == "preference" and report["study_mode"] is False
        assert [t["name"] for t in report["teachers"]] == ["teacher", "teacher2", "oracle"]
        # The card and the report are one set of rows.
        assert {t["name"]: t for t in api.get(f"/api/runs/{rid}/invites").json()}[name]["labels_used"] == next(
            t for t in report["teachers"] if t["name"] == name
        )["labels_used"]
        return dict(next(t for t in report["teachers"] if t["name"] == name))

    t = row()
    assert t["labels"] == 3 and t["labels_used"] == 0 and t["median_seconds"] == 1.5  # nothing taken yet
    with transaction(api.factory) as s:  # the learner takes all three
        for label in s.scalars(select(LabelRecord).where(LabelRecord.run_id == rid)):
            label.used_gen = 1
    # Of the three taken: one is can't tell (never a comparison), one answers a gold query (scored only).
    assert row()["labels_used"] == 1
    with transaction(api.factory) as s:
        run = s.get(Run, rid)
        assert run is not None
        run.config = {**run.config, "feedback": {**run.config.get("feedback", {}), "gold_trains": True}}
    assert row()["labels_used"] == 2 and row()["gold"]["answered"] == 1
    assert row("teacher2")["labels"] == 0 and row("teacher2")["fit"] is None
    assert api.get(f"/api/runs/{rid}/teachers/report", "teacher").status_code == 403
    assert api.get("/api/runs/999999/teachers/report").status_code == 404


def test_a_ranking_teachers_noise_is_fitted_from_their_rankings(api: Any) -> None:
    """Rankings of 4 clips by a simulated teacher with known beta and position bias, stored as the
    API stores them: the report's fit is of rankings, and its intervals hold the truth."""
    from backend.learner.config import FeedbackKind
    from backend.learner.feedback import RESPONSE_VERSION, response_to_json
    from backend.teachers import SimulatedTeacher, TeacherParams
    from storage.models import LabelRecord, Run

    rid, uid = api.ids["run"], _uid(api, "teacher")
    teacher = SimulatedTeacher(TeacherParams(beta=0.05, position_bias=1.0), seed=5)
    rng = np.random.default_rng(4)
    with transaction(api.factory) as s:
        run = s.get(Run, rid)
        assert run is not None
        run.config = {**run.config, "feedback": {"kind": "ranking", "clips_per_query": 4}}
        for i in range(60):
            q = f.query(s, api.artifacts, run, 100 + i, clips=4, kind="ranking")
            returns = []
            for item in q.items:
                traj = s.get(TrajectoryRecord, item.trajectory_id)
                assert traj is not None
                traj.true_return = float(rng.uniform(0, 200))
                returns.append(traj.true_return)
            response = response_to_json(teacher.respond(FeedbackKind.RANKING, returns))
            s.add(LabelRecord(query_id=q.id, run_id=rid, user_id=uid, response=response,
                              response_version=RESPONSE_VERSION))  # fmt: skip
    report = api.get(f"/api/runs/{rid}/teachers/report").json()
    assert report["feedback_kind"] == "ranking" and report["clips_per_query"] == 4
    fit = next(t for t in report["teachers"] if t["name"] == "teacher")["fit"]
    assert fit["kind"] == "ranking" and fit["answers"] == 60
    assert fit["beta"]["low"] <= 0.05 <= fit["beta"]["high"] and fit["beta"]["high"] < 0.2
    assert fit["position_bias"]["low"] <= 1.0 <= fit["position_bias"]["high"] and fit["position_bias"]["low"] > 0
