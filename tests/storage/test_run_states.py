"""Every move of a run's status, on both databases: the table itself, the API's requests, the
worker's outcomes, silent workers, a request racing a release, and feedback racing a completion."""

from __future__ import annotations

import threading
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy import func, select, update

from storage.db import transaction
from storage.models import (
    TERMINAL_STATUSES,
    DemonstrationRecord,
    EventRecord,
    LabelRecord,
    QueryRecord,
    QueryStatus,
    Role,
    Run,
    RunStatus,
    utcnow,
)
from storage.queue import RunEnded, answer, lock_open_run
from storage.run_states import (
    ACTION_MOVES,
    OUTCOME_MOVES,
    FeedbackArrived,
    RunAction,
    TransitionRefused,
    WorkerOutcome,
    allowed_actions,
    release,
    request,
)
from storage.runs import claim_run, heartbeat
from tests import factories as f
from tests.factories import FIRST

S = RunStatus


def test_the_table_ends_runs_only_through_workers_or_stop_and_never_leaves_an_end() -> None:
    for action, moves in ACTION_MOVES.items():
        assert not set(moves) & set(TERMINAL_STATUSES), f"{action} moves an ended run"
        for old, new in moves.items():
            assert new in (S.STOPPED, S.STOPPING) or new not in TERMINAL_STATUSES or action is RunAction.STOP, (
                old,
                new,
            )
    for moves in OUTCOME_MOVES.values():
        assert set(moves) == {S.RUNNING, S.PAUSING, S.STOPPING}  # only a held run is released
    assert allowed_actions(S.RUNNING) == [RunAction.PAUSE, RunAction.STOP]
    assert allowed_actions(S.PAUSING) == [RunAction.RESUME, RunAction.STOP]
    assert allowed_actions(S.PAUSED) == [RunAction.RESUME, RunAction.STOP]
    assert allowed_actions(S.STOPPING) == []
    for ended in TERMINAL_STATUSES:
        assert allowed_actions(ended) == []


def _run(factory: Any, status: RunStatus = S.QUEUED) -> int:
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.status = status
        return r.id


def _act(factory: Any, run_id: int, action: RunAction) -> RunStatus:
    with transaction(factory) as s:
        run = s.get(Run, run_id)
        assert run is not None
        return request(s, run, action)


def _status(factory: Any, run_id: int) -> RunStatus:
    with factory() as s:
        return s.scalar(select(Run.status).where(Run.id == run_id))


@pytest.mark.parametrize(
    ("start", "action", "expect"),
    [(old, a, new) for a, moves in ACTION_MOVES.items() for old, new in moves.items()]
    + [(old, a, None) for a, moves in ACTION_MOVES.items() for old in RunStatus if old not in moves],
)
def test_every_request_in_every_status(db: Any, start: RunStatus, action: RunAction, expect: RunStatus | None) -> None:
    _, factory = db
    rid = _run(factory, start)
    if expect is None:
        with pytest.raises(TransitionRefused, match=f"is {start.value}; cannot {action.value}"):
            _act(factory, rid, action)
        assert _status(factory, rid) is start
    else:
        assert _act(factory, rid, action) is expect and _status(factory, rid) is expect


def test_pause_shows_at_once_and_the_worker_confirms_it(db: Any) -> None:
    _, factory = db
    rid = _run(factory)
    with transaction(factory) as s:
        claim = claim_run(s, "w", 60)
    assert claim is not None
    assert _act(factory, rid, RunAction.PAUSE) is S.PAUSING  # visible before the worker acts
    with transaction(factory) as s:
        assert heartbeat(s, rid, claim.epoch, {"env_steps": 3}) is S.PAUSING  # the worker learns of it
        assert release(s, rid, claim.epoch, WorkerOutcome.INTERRUPTED, progress={"env_steps": 4}) is S.PAUSED
    with factory() as s:
        run = s.get(Run, rid)
        assert run is not None and run.worker_id is None and run.env_steps == 4 and run.finished_at is None
    assert _act(factory, rid, RunAction.RESUME) is S.QUEUED


def test_a_shutting_down_worker_hands_a_running_run_back_and_a_finished_one_completes(db: Any) -> None:
    _, factory = db
    rid = _run(factory)
    for outcome, expect in ((WorkerOutcome.INTERRUPTED, S.QUEUED), (WorkerOutcome.FINISHED, S.COMPLETED)):
        with transaction(factory) as s:
            claim = claim_run(s, "w", 60)
            assert claim is not None
            assert release(s, rid, claim.epoch, outcome) is expect
    with factory() as s:
        run = s.get(Run, rid)
        assert run is not None and run.finished_at is not None


def test_stop_expires_the_open_pairs_of_the_run(db: Any, tmp_path: Any) -> None:
    _, factory = db
    from storage.artifacts import ArtifactStore

    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run = f.run(s, admin)
        f.query(s, ArtifactStore(tmp_path), run, 0)
        rid = run.id
    assert _act(factory, rid, RunAction.STOP) is S.STOPPED
    with factory() as s:
        assert s.scalars(select(QueryRecord.status).where(QueryRecord.run_id == rid)).all() == [QueryStatus.EXPIRED]
        kinds = s.scalars(select(EventRecord.payload).where(EventRecord.run_id == rid, EventRecord.kind == "status"))
        assert {"status": "stopped", "was": "queued", "error": None} in list(kinds)


@pytest.mark.parametrize(("held", "becomes"), [(S.PAUSING, S.PAUSED), (S.STOPPING, S.STOPPED)])
def test_a_silent_workers_pending_request_takes_effect_instead_of_a_takeover(
    db: Any, held: RunStatus, becomes: RunStatus
) -> None:
    _, factory = db
    rid = _run(factory)
    with transaction(factory) as s:
        assert claim_run(s, "w1", 60) is not None
    _act(factory, rid, RunAction.PAUSE if held is S.PAUSING else RunAction.STOP)
    with transaction(factory) as s:
        s.execute(update(Run).where(Run.id == rid).values(heartbeat_at=utcnow() - timedelta(seconds=120)))
    with transaction(factory) as s:
        assert claim_run(s, "w2", 60) is None  # nothing to train: the request is carried out
    assert _status(factory, rid) is becomes


def test_a_request_that_races_a_release_is_decided_on_the_new_status(db: Any) -> None:
    _, factory = db
    rid = _run(factory)
    with transaction(factory) as s:
        claim = claim_run(s, "w", 60)
    assert claim is not None
    with transaction(factory) as api:
        run = api.get(Run, rid)
        assert run is not None and run.status is S.RUNNING  # the API read "running" ...
        # ... and before it wrote, the worker's release landed (the object in hand is stale).
        api.execute(update(Run).where(Run.id == rid).values(status=S.COMPLETED)
                    .execution_options(synchronize_session=False))  # fmt: skip
        assert run.status is S.RUNNING
        with pytest.raises(TransitionRefused, match="is completed; cannot pause"):
            request(api, run, RunAction.PAUSE)
    assert _status(factory, rid) is S.COMPLETED


def _leased_query(factory: Any, tmp_path: Any) -> tuple[int, int, int]:
    from storage.artifacts import ArtifactStore

    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run = f.run(s, admin)
        q = f.query(s, ArtifactStore(tmp_path), run, 0)
        q.status, q.leased_to, q.lease_expires_at = QueryStatus.LEASED, admin.id, utcnow() + timedelta(minutes=5)
        return run.id, q.id, admin.id


def test_a_learner_completes_only_once_its_final_state_holds_every_label(db: Any, tmp_path: Any) -> None:
    _, factory = db
    rid, qid, uid = _leased_query(factory, tmp_path)
    with transaction(factory) as s:
        claim = claim_run(s, "w", 60)
    assert claim is not None
    with transaction(factory) as s:
        query = s.get(QueryRecord, qid)
        assert query is not None
        label = answer(s, query, uid, FIRST, 1, None).label.id
    with pytest.raises(FeedbackArrived), transaction(factory) as s:
        release(s, rid, claim.epoch, WorkerOutcome.FINISHED, holds_feedback=True)
    assert _status(factory, rid) is S.RUNNING  # rolled back: still held, the pair still open
    with transaction(factory) as s:  # the learner takes it into a checkpoint of generation 0
        s.execute(update(LabelRecord).where(LabelRecord.id == label).values(used_gen=0))
    with transaction(factory) as s:
        assert release(s, rid, claim.epoch, WorkerOutcome.FINISHED, holds_feedback=True) is S.COMPLETED


def test_feedback_for_an_ended_run_is_refused_not_left_unused(db: Any, tmp_path: Any) -> None:
    _, factory = db
    rid, qid, uid = _leased_query(factory, tmp_path)
    with transaction(factory) as s:
        s.execute(update(Run).where(Run.id == rid).values(status=S.COMPLETED))
    with pytest.raises(RunEnded, match="is completed; it takes no more feedback"), transaction(factory) as s:
        query = s.get(QueryRecord, qid)
        assert query is not None
        answer(s, query, uid, FIRST, 1, None)
    with factory() as s:
        assert s.scalar(select(func.count()).select_from(LabelRecord)) == 0


def test_a_demonstration_being_written_holds_back_the_completion_until_it_is_committed(
    database_url: str, db: Any, tmp_path: Any
) -> None:
    """The race that the row lock closes: feedback committed between the learner's last look and
    its completion. The completion waits for the upload's transaction and then sees it."""
    if not database_url.startswith("postgresql"):
        pytest.skip("SQLite serialises every write transaction (BEGIN IMMEDIATE) already")
    _, factory = db
    rid, _, uid = _leased_query(factory, tmp_path)
    with transaction(factory) as s:
        claim = claim_run(s, "w", 60)
    assert claim is not None
    outcome: list[object] = []

    def complete() -> None:
        try:
            with transaction(factory) as s:
                outcome.append(release(s, rid, claim.epoch, WorkerOutcome.FINISHED, holds_feedback=True))
        except FeedbackArrived as exc:
            outcome.append(exc)

    with transaction(factory) as api:  # what the upload endpoint does
        lock_open_run(api, rid)  # held until commit
        api.add(DemonstrationRecord(run_id=rid, user_id=uid, name="d", length=1, true_return=0.0, success=False,
                                    array_path="d.npz"))  # fmt: skip
        api.flush()
        worker = threading.Thread(target=complete)
        worker.start()
        worker.join(1.0)
        assert worker.is_alive() and not outcome  # the completion waits on the lock
    worker.join(10)
    assert len(outcome) == 1 and isinstance(outcome[0], FeedbackArrived)
    assert _status(factory, rid) is S.RUNNING
