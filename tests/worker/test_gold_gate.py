"""The gold gate, both ways: a teacher whose gold accuracy falls below the run's gate has their
labels held back from the learner (and from the run's count of unused feedback) until the admin
releases them, which sends them on, or drops them, which keeps them out for good."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from sqlalchemy import select

from backend.worker.db_feedback import DatabaseFeedback
from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.feedback import unused_feedback
from storage.models import LabelRecord, QueryRecord, QueryStatus, Role, TrajectoryRecord
from storage.queue import answer
from storage.teachers import drop_held, held_counts, release_hold
from tests import factories as f
from tests.worker.test_db_feedback import _mark_ready, _queries

GOLD = 12


def _answer(factory: Any, learner_qid: int, uid: int, right: bool) -> None:
    """The teacher answers the query: for the clip of higher true return if ``right``."""
    with transaction(factory) as s:
        q = s.scalars(select(QueryRecord).where(QueryRecord.learner_qid == learner_qid)).one()
        q.status, q.leased_to = QueryStatus.LEASED, uid
        s.flush()
        r = [s.get(TrajectoryRecord, i.trajectory_id).true_return for i in q.items]  # type: ignore[union-attr]
        first_better = r[0] > r[1]
        answer(s, q, uid, f.FIRST if first_better == right else f.SECOND, 1, 10)


def _taken(src: DatabaseFeedback) -> list[int]:
    return sorted(a.query_id for a in src.collect_answers())


def _run_with_teachers(factory: Any, names: str) -> tuple[int, dict[str, int]]:
    """A run and an invited oracle teacher per letter of ``names``."""
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run = f.run(s, admin)
        users = {}
        for name in names:
            u, _ = f.user(s, Role.ORACLE, name)
            f.invite(s, u, run)
            users[name] = u.id
        return run.id, users


def test_a_teacher_below_the_gate_is_held_until_released_or_dropped(db: Any, tmp_path: Any) -> None:
    _, factory = db
    run_id, users = _run_with_teachers(factory, "abc")
    a, b, c = users["a"], users["b"], users["c"]
    src = DatabaseFeedback(factory, ArtifactStore(tmp_path / "art"), run_id, "point-reach", gate=(4, 0.7))
    src.recover()
    queries = _queries(0, GOLD + 8)
    src.submit_queries([replace(q, gold=q.query_id < GOLD) for q in queries])
    _mark_ready(factory)
    with factory() as s:
        assert sorted(s.scalars(select(QueryRecord.learner_qid).where(QueryRecord.gold.is_(True)))) == list(range(GOLD))

    for qid in range(4):  # a: every gold query wrong
        _answer(factory, qid, a, right=False)
    for qid in range(4, 8):  # b: every gold query right
        _answer(factory, qid, b, right=True)
    for qid, who in ((12, a), (13, a), (14, b), (15, b)):
        _answer(factory, qid, who, right=True)

    # b's six go to the learner (its gold answers too: the learner scores them); a is held.
    answers = src.collect_answers()
    assert sorted(x.query_id for x in answers) == [4, 5, 6, 7, 14, 15]
    assert [x.gold for x in sorted(answers, key=lambda x: x.query_id)] == [True] * 4 + [False] * 2
    with factory() as s:
        assert held_counts(s, run_id) == {a: 6}
        assert unused_feedback(s, run_id) == 0  # the run may finish: held labels are not owed
    _answer(factory, 16, a, right=True)
    assert _taken(src) == []  # further labels wait too

    # Released: everything held goes on, and the gate does not trip again for this run.
    with transaction(factory) as s:
        assert release_hold(s, run_id, a) == 7
    assert _taken(src) == [0, 1, 2, 3, 12, 13, 16]
    _answer(factory, 17, a, right=True)
    assert _taken(src) == [17]

    # Dropped: kept in the record, never trained on; the hold stays for what comes later.
    for qid in range(8, 12):
        _answer(factory, qid, c, right=False)
    _answer(factory, 18, c, right=True)
    assert _taken(src) == []
    with transaction(factory) as s:
        assert drop_held(s, run_id, c) == 5
    _answer(factory, 19, c, right=True)
    assert _taken(src) == []
    with factory() as s:
        assert held_counts(s, run_id) == {c: 1}
        dropped = s.scalars(select(LabelRecord.id).where(LabelRecord.dropped_at.is_not(None))).all()
        assert len(dropped) == 5
        assert unused_feedback(s, run_id) == 0


def test_without_a_gate_nobody_is_held(db: Any, tmp_path: Any) -> None:
    _, factory = db
    run_id, users = _run_with_teachers(factory, "a")
    uid = users["a"]
    src = DatabaseFeedback(factory, ArtifactStore(tmp_path / "art"), run_id, "point-reach")
    src.recover()
    src.submit_queries([replace(q, gold=True) for q in _queries(0, 5)])
    _mark_ready(factory)
    for qid in range(5):
        _answer(factory, qid, uid, right=False)
    assert _taken(src) == [0, 1, 2, 3, 4]
