"""The database feedback source: queries become rows, labels flow back, and a learner restored
from a checkpoint gets back everything used or asked after that checkpoint."""

from __future__ import annotations

from typing import Any

import pytest
from sqlalchemy import select, update

from backend.learner.feedback import Choice, PreferenceResponse, Query
from backend.worker.db_feedback import DatabaseFeedback, DatabaseMetrics
from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.models import ClipStatus, DemonstrationRecord, MetricRecord, QueryRecord, Role, Run, TrajectoryRecord
from storage.queue import answer, lease_next
from storage.runs import LostClaim
from tests import factories as f


def _run_and_teacher(factory: Any) -> tuple[int, int]:
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        teacher, _ = f.user(s, Role.ORACLE)
        return f.run(s, admin).id, teacher.id


def _teach(factory: Any, uid: int, run_id: int, n: int, label: str = "left") -> list[int]:
    done = []
    for _ in range(n):
        with transaction(factory) as s:
            q = lease_next(s, uid, [run_id], 60)
            assert q is not None
            q.ready = True
            answer(s, q, uid, f.RESPONSES[label], 1, 10)
            done.append(q.id)
    return done


def _queries(start: int, n: int) -> list[Query]:
    out = []
    for i in range(start, start + n):
        a, b = f.point_reach_trajectory(2 * i), f.point_reach_trajectory(2 * i + 1)
        a.traj_id, b.traj_id = 2 * i, 2 * i + 1
        out.append(Query(i, (a, b)))
    return out


def _mark_ready(factory: Any) -> None:
    with transaction(factory) as s:
        for q in s.scalars(select(QueryRecord)):
            q.ready = True


def test_feedback_survives_a_lost_learner_state(db: Any, tmp_path: Any) -> None:
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    run_id, uid = _run_and_teacher(factory)
    src = DatabaseFeedback(factory, artifacts, run_id, "point-reach")
    src.recover()
    src.submit_queries(_queries(0, 3))
    with factory() as s:
        trajs = s.scalars(select(TrajectoryRecord)).all()
        assert len(trajs) == 6 and all(t.clip_status is ClipStatus.PENDING for t in trajs)
        assert all(artifacts.path(t.array_path).is_file() for t in trajs)
    _mark_ready(factory)
    _teach(factory, uid, run_id, 2)
    first = PreferenceResponse(Choice.FIRST)
    assert [(a.query_id, a.response) for a in src.collect_answers()] == [(0, first), (1, first)]
    assert src.collect_answers() == []  # each label once
    checkpoint = src.state_dict()  # the learner checkpoints here (generation 0)

    # After the checkpoint: one more label used, a new round asked, a demonstration taken.
    _teach(factory, uid, run_id, 1, "right")
    assert [a.query_id for a in src.collect_answers()] == [2]
    src.submit_queries(_queries(3, 2))
    _mark_ready(factory)
    _teach(factory, uid, run_id, 1, "equal")
    demo = f.point_reach_trajectory(99)
    with transaction(factory) as s:
        rec = DemonstrationRecord(run_id=run_id, user_id=uid, length=len(demo), true_return=0.0, success=False,
                                  array_path="runs/1/demonstrations/1.npz")  # fmt: skip
        s.add(rec)
    from backend.learner.trajectory import save_trajectories

    save_trajectories(artifacts.path("runs/1/demonstrations/1.npz"), [demo], {})
    assert len(src.collect_demonstrations()) == 1
    # ... and then the worker is killed. A new one restores the checkpoint:
    restored = DatabaseFeedback(factory, artifacts, run_id, "point-reach")
    restored.load_state_dict(checkpoint)
    back = restored.recover()
    assert back == {"labels": 1, "demonstrations": 1, "queries": 2}  # the equal label was never taken
    answers = restored.collect_answers()
    # Query 2 was asked before the checkpoint: its id is known. Query 3 was asked by the lost
    # state: its answer carries the pair.
    assert answers[0].query_id == 2 and answers[0].trajectories is None
    assert answers[0].response == PreferenceResponse(Choice.SECOND)
    assert answers[1].query_id == -1 and answers[1].response == PreferenceResponse(Choice.EQUAL)
    assert answers[1].trajectories is not None and len(answers[1].trajectories[0]) == 40
    assert len(restored.collect_demonstrations()) == 1
    assert restored.gen == checkpoint["gen"] + 1


def test_metrics_rows_and_truncation(db: Any) -> None:
    _, factory = db
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run_id = f.run(s, admin).id
    sink = DatabaseMetrics(factory, run_id)
    sink.write({"step": 0, "env_steps": 100, "phase": "learning", "eval/success": 0.5, "train/x": float("nan")})
    sink.write({"step": 100, "env_steps": 200, "eval/success": 0.7})
    sink.truncate_after(150)
    with factory() as s:
        rows = s.execute(select(MetricRecord.name, MetricRecord.env_steps, MetricRecord.value)).all()
    assert rows == [("eval/success", 100, 0.5)]


def test_a_learner_that_lost_its_claim_takes_no_feedback(db: Any, tmp_path: Any) -> None:
    from storage.runs import claim_run

    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    run_id, uid = _run_and_teacher(factory)
    with transaction(factory) as s:
        first = claim_run(s, "frozen", 60)
    assert first is not None
    zombie = DatabaseFeedback(factory, artifacts, run_id, "point-reach", epoch=first.epoch)
    zombie.submit_queries(_queries(0, 2))
    _mark_ready(factory)
    with transaction(factory) as s:  # the frozen worker was taken over ...
        s.execute(update(Run).where(Run.id == run_id).values(epoch=first.epoch + 1, worker_id="new"))
    _teach(factory, uid, run_id, 2)
    assert zombie.collect_answers() == []  # ... so when it thaws it takes nothing
    with pytest.raises(LostClaim):
        zombie.submit_queries(_queries(2, 1))  # and asks nothing
    owner = DatabaseFeedback(factory, artifacts, run_id, "point-reach", epoch=first.epoch + 1)
    assert len(owner.collect_answers()) == 2  # the labels wait for the worker that holds the run
