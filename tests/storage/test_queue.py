from __future__ import annotations

import threading
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy import func, select, update

from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.feedback import queue_and_progress, queue_tally, teacher_progress
from storage.models import LabelRecord, QueryRecord, QueryStatus, Role, Run, RunStatus, User, utcnow
from storage.queue import (
    QueueConflict,
    answer,
    expire_open_queries,
    lease_next,
    release_leases,
    undo_last,
)
from storage.run_states import RunAction, request
from tests import factories as f
from tests.factories import FIRST, SECOND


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
        answer(s, s.get(QueryRecord, a.id), ids["t1"], FIRST, 1, 100)


def test_answer_is_idempotent_and_conflicts_are_refused(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        q = lease_next(s, ids["t1"], [ids["run"]], 60)
        assert q is not None
        first = answer(s, q, ids["t1"], FIRST, 1, 1200)
    with transaction(factory) as s:
        q2 = s.get(QueryRecord, q.id)
        repeat = answer(s, q2, ids["t1"], FIRST, 1, 1200)
        assert not repeat.created and repeat.label.id == first.label.id
        with pytest.raises(QueueConflict, match="already answered"):
            answer(s, q2, ids["t1"], SECOND, 1, 10)
        with pytest.raises(QueueConflict, match="another teacher"):
            answer(s, q2, ids["t2"], FIRST, 1, 10)
        assert s.scalar(select(func.count()).select_from(LabelRecord)) == 1
        assert q2.status is QueryStatus.ANSWERED


def test_undo_only_before_the_learner_used_the_label(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        q = lease_next(s, ids["t1"], [ids["run"]], 60)
        assert q is not None
        answer(s, q, ids["t1"], FIRST, 1, 5)
    with transaction(factory) as s:
        back = undo_last(s, ids["t1"], [ids["run"]], 60)
        assert back.id == q.id and back.status is QueryStatus.LEASED and back.leased_to == ids["t1"]
        answer(s, back, ids["t1"], SECOND, 1, 5)  # answer it again, differently
    with transaction(factory) as s:
        s.execute(update(LabelRecord).where(LabelRecord.retracted_at.is_(None)).values(used_gen=0))
    with transaction(factory) as s, pytest.raises(QueueConflict, match="already used"):
        undo_last(s, ids["t1"], [ids["run"]], 60)
    with transaction(factory) as s:
        labels = s.scalars(select(LabelRecord).order_by(LabelRecord.id)).all()
        assert [(lab.response, lab.retracted_at is not None) for lab in labels] == [(FIRST, True), (SECOND, False)]


def test_progress_counts_live_labels_and_the_latest_round(setup: Any, tmp_path: Any) -> None:
    factory, ids = setup
    run, t1, t2 = ids["run"], ids["t1"], ids["t2"]
    with transaction(factory) as s:
        p = teacher_progress(s, t1, [run], run)
        assert (p.labels, p.round, p.round_answered, p.round_size) == (0, 0, 0, 4)
        for user in (t1, t1, t2):
            q = lease_next(s, user, [run], 60)
            assert q is not None
            answer(s, q, user, FIRST, 1, 5)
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
        # Every shape of the prebuilt statement: all runs (admin) and no run named.
        assert teacher_progress(s, t1, None, run) == p
        assert teacher_progress(s, t1, None, None).labels == teacher_progress(s, t1, [run], None).labels == 1
        # A new round of the learner starts a new count.
        r = s.get(Run, run)
        assert r is not None
        f.query(s, ArtifactStore(tmp_path / "art"), r, 10).round = 1
    with transaction(factory) as s:
        p = teacher_progress(s, t1, [run], run)
        assert (p.labels, p.round, p.round_answered, p.round_size) == (1, 1, 0, 1)


def test_queue_and_progress_in_one_statement_agree_with_each_on_its_own(setup: Any) -> None:
    factory, ids = setup
    run, t1 = ids["run"], ids["t1"]

    def check(expect_ready: int, expect_rendering: int) -> None:
        with transaction(factory) as s:
            for scope in (None, [run], []):
                for of_run in (run, None):
                    both = queue_and_progress(s, t1, scope, of_run)
                    assert both == (queue_tally(s, scope), teacher_progress(s, t1, scope, of_run))
            tally, progress = queue_and_progress(s, t1, [run], run)
            assert (tally.ready, tally.rendering, progress.labels) == (expect_ready, expect_rendering, 1)

    with transaction(factory) as s:
        q = lease_next(s, t1, [run], 60)
        assert q is not None
        answer(s, q, t1, FIRST, 1, 5)
    check(3, 0)
    with transaction(factory) as s:  # a pair whose clips are still rendering: the tally looks further
        s.execute(update(QueryRecord).where(QueryRecord.id == ids["queries"][0]).values(ready=False))
    check(2, 1)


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


def _expire(factory: Any, query_ids: list[int]) -> None:
    with transaction(factory) as s:
        s.execute(
            update(QueryRecord)
            .where(QueryRecord.id.in_(query_ids))
            .values(lease_expires_at=utcnow() - timedelta(seconds=1))
        )


def _second_run(factory: Any, ids: dict[str, Any], tmp_path: Any, n: int = 2) -> tuple[int, list[int]]:
    with transaction(factory) as s:
        owner = s.get(User, ids["admin"])
        assert owner is not None
        run = f.run(s, owner)
        return run.id, [f.query(s, ArtifactStore(tmp_path / "art2"), run, 10 + i).id for i in range(n)]


def test_leases_left_on_one_run_never_lock_the_teacher_out_of_another(setup: Any, tmp_path: Any) -> None:
    factory, ids = setup
    other, other_queries = _second_run(factory, ids, tmp_path)
    with transaction(factory) as s:
        held: list[int] = []
        for _ in range(3):  # a page shown, its prefetch, an undo: then the page was left
            q = lease_next(s, ids["admin"], [ids["run"]], 60, exclude=held)
            assert q is not None
            held.append(q.id)
        # The limit is per run: the admin's three live leases on the first run leave the other free.
        q = lease_next(s, ids["admin"], [other], 60)
        assert q is not None and q.id in other_queries
        # All runs in scope (the admin's #/label): the held pair first, then the other run's.
        assert lease_next(s, ids["admin"], None, 60).id == held[0]
        assert lease_next(s, ids["admin"], None, 60, exclude=[*held, q.id]).id in other_queries
        # On the first run itself the limit holds while the leases are live ...
        assert lease_next(s, ids["admin"], [ids["run"]], 60, exclude=held) is None
    _expire(factory, held)
    with transaction(factory) as s:
        # ... and expired leases never count.
        q = lease_next(s, ids["admin"], [ids["run"]], 60, exclude=held)
        assert q is not None and q.id == ids["queries"][0]


def test_released_leases_go_back_to_the_queue(setup: Any) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        a = lease_next(s, ids["t1"], [ids["run"]], 60)
        b = lease_next(s, ids["t1"], [ids["run"]], 60, exclude=[a.id] if a else [])
        c = lease_next(s, ids["t2"], [ids["run"]], 60)
        assert a is not None and b is not None and c is not None
        assert release_leases(s, ids["t1"], [ids["run"]], [a.id, b.id, c.id]) == 2  # only the caller's
    with transaction(factory) as s:
        statuses = {q.id: (q.status, q.leased_to) for q in s.scalars(select(QueryRecord))}
        assert statuses[a.id] == statuses[b.id] == (QueryStatus.PENDING, None)
        assert statuses[c.id] == (QueryStatus.LEASED, ids["t2"])
        assert lease_next(s, ids["t2"], [ids["run"]], 60, exclude=[c.id]).id == a.id  # highest first again
        with pytest.raises(QueueConflict, match="do not hold"):
            answer(s, s.get(QueryRecord, b.id), ids["t1"], FIRST, 1, 5)


@pytest.mark.parametrize("action", [RunAction.PAUSE, RunAction.STOP])
def test_pausing_or_stopping_a_run_releases_its_leases(setup: Any, action: RunAction) -> None:
    factory, ids = setup
    with transaction(factory) as s:
        s.get(Run, ids["run"]).status = RunStatus.RUNNING
        assert lease_next(s, ids["t1"], [ids["run"]], 60) is not None
    with transaction(factory) as s:
        run = s.get(Run, ids["run"])
        assert request(s, run, action) in (RunStatus.PAUSING, RunStatus.STOPPING)
        leased = s.scalar(select(func.count()).where(QueryRecord.status == QueryStatus.LEASED))
        assert leased == 0
        assert lease_next(s, ids["t1"], [ids["run"]], 60) is None  # a halted run hands out no pairs
    if action is RunAction.PAUSE:
        with transaction(factory) as s:
            request(s, s.get(Run, ids["run"]), RunAction.RESUME)
            assert lease_next(s, ids["t1"], [ids["run"]], 60) is not None
