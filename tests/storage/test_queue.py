from __future__ import annotations

import threading
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy import func, select, update

from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.models import LabelRecord, QueryRecord, QueryStatus, Role, Run, RunStatus
from storage.queue import QueueConflict, answer, expire_open_queries, lease_next, teacher_progress, undo_last
from tests import factories as f


@pytest.fixture
def setup(db: Any, tmp_path: Any) -> Any:
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN, "admin")
        t1, _ = f.user(s, Role.TEACHER, "t1")
        t2, _ = f.user(s, Role.TEACHER, "t2")
        run = f.run(s, admin)
        queries = [f.query(s, artifacts, run, i, priority=i) for i in range(4)]
        ids = {"admin": admin.id, "t1": t1.id, "t2": t2.id, "run": run.id, "queries": [q.id for q in queries]}
    return factory, ids


def test_highest_priority_first_and_never_twice(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        a = lease_next(s, ids["t1"], [ids["run"]], 60)
        b = lease_next(s, ids["t2"], [ids["run"]], 60)
        again = lease_next(s, ids["t1"], [ids["run"]], 60)
        prefetch = lease_next(s, ids["t1"], [ids["run"]], 60, exclude=[a.id] if a else [])
    assert a is not None and b is not None and again is not None and prefetch is not None
    assert a.id == ids["queries"][3] and b.id == ids["queries"][2]  # priorities 3 then 2
    assert again.id == a.id  # a teacher who asks again gets the pair they hold
    assert prefetch.id not in (a.id, b.id)


def test_expired_lease_returns_the_pair(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        a = lease_next(s, ids["t1"], [ids["run"]], 60)
        assert a is not None
        s.execute(update(QueryRecord).where(QueryRecord.id == a.id).values(lease_expires_at=a.lease_expires_at
                  - timedelta(seconds=120)))  # fmt: skip
    with transaction(factory) as s:
        b = lease_next(s, ids["t2"], [ids["run"]], 60)
        assert b is not None and b.id == a.id and b.leased_to == ids["t2"]
    with transaction(factory) as s, pytest.raises(QueueConflict, match="do not hold"):
        answer(s, s.get(QueryRecord, a.id), ids["t1"], "first", 100)


def test_answer_is_idempotent_and_conflicts_are_refused(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        q = lease_next(s, ids["t1"], [ids["run"]], 60)
        assert q is not None
        first = answer(s, q, ids["t1"], "first", 1200)
    with transaction(factory) as s:
        q2 = s.get(QueryRecord, q.id)
        repeat = answer(s, q2, ids["t1"], "first", 1200)
        assert not repeat.created and repeat.label.id == first.label.id
        with pytest.raises(QueueConflict, match="already answered"):
            answer(s, q2, ids["t1"], "second", 10)
        with pytest.raises(QueueConflict, match="another teacher"):
            answer(s, q2, ids["t2"], "first", 10)
        assert s.scalar(select(func.count()).select_from(LabelRecord)) == 1
        assert q2.status is QueryStatus.ANSWERED


def test_undo_only_before_the_learner_used_the_label(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        q = lease_next(s, ids["t1"], [ids["run"]], 60)
        assert q is not None
        answer(s, q, ids["t1"], "first", 5)
    with transaction(factory) as s:
        back = undo_last(s, ids["t1"], [ids["run"]], 60)
        assert back.id == q.id and back.status is QueryStatus.LEASED and back.leased_to == ids["t1"]
        answer(s, back, ids["t1"], "second", 5)  # answer it again, differently
    with transaction(factory) as s:
        s.execute(update(LabelRecord).where(LabelRecord.retracted_at.is_(None)).values(used_gen=0))
    with transaction(factory) as s, pytest.raises(QueueConflict, match="already used"):
        undo_last(s, ids["t1"], [ids["run"]], 60)
    with transaction(factory) as s:
        labels = s.scalars(select(LabelRecord).order_by(LabelRecord.id)).all()
        assert [(lab.label, lab.retracted_at is not None) for lab in labels] == [("first", True), ("second", False)]


def test_progress_counts_live_labels_and_the_latest_round(setup: Any, tmp_path: Any) -> None:
    factory, ids = setup
    run, t1, t2 = ids["run"], ids["t1"], ids["t2"]
    with transaction(factory) as s:
        p = teacher_progress(s, t1, [run], run)
        assert (p.labels, p.round, p.round_answered, p.round_size) == (0, 0, 0, 4)
        for user in (t1, t1, t2):
            q = lease_next(s, user, [run], 60)
            assert q is not None
            answer(s, q, user, "first", 5)
    with transaction(factory) as s:
        p = teacher_progress(s, t1, [run], run)
        assert (p.labels, p.round, p.round_answered, p.round_size) == (2, 0, 3, 4)
        undo_last(s, t1, [run], 60)
    with transaction(factory) as s:
        # An undo takes one back from both counts, once.
        p = teacher_progress(s, t1, [run], run)
        assert (p.labels, p.round_answered) == (1, 2)
        assert teacher_progress(s, t2, [run], run).labels == 1
        assert teacher_progress(s, t1, [], None) == type(p)(labels=0, round=None, round_answered=0, round_size=0)
        # A new round of the learner starts a new count.
        r = s.get(Run, run)
        assert r is not None
        f.query(s, ArtifactStore(tmp_path / "art"), r, 10).round = 1
    with transaction(factory) as s:
        p = teacher_progress(s, t1, [run], run)
        assert (p.labels, p.round, p.round_answered, p.round_size) == (1, 1, 0, 1)


def test_ended_runs_leave_the_queue(setup: Any) -> None:
    factory, ids = setup
    from storage.models import Run

    with transaction(factory) as s:
        s.get(Run, ids["run"]).status = RunStatus.STOPPED
        assert expire_open_queries(s, ids["run"]) == 4
        assert lease_next(s, ids["t1"], [ids["run"]], 60) is None


def test_concurrent_teachers_never_share_a_pair(setup: Any) -> None:
    factory, ids = setup
    got: list[int] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def teacher(uid: int) -> None:
        try:
            with transaction(factory) as s:
                q = lease_next(s, uid, [ids["run"]], 60)
                if q is not None:
                    with lock:
                        got.append(q.id)
        except BaseException as exc:
            errors.append(exc)

    with transaction(factory) as s:
        users = [f.user(s, Role.TEACHER, f"c{i}")[0].id for i in range(8)]
    threads = [threading.Thread(target=teacher, args=(u,)) for u in users]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(got) == 4 and len(set(got)) == 4  # four pairs, eight teachers: each pair once
