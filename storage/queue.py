"""The preference-query queue: leases, answers and undo, safe under concurrent teachers.

Every state change is a conditional UPDATE (compare-and-set on the row's status and holder),
so two teachers can never hold or answer the same pair, on SQLite and PostgreSQL alike; on
PostgreSQL the candidate row is also picked with ``FOR UPDATE SKIP LOCKED`` so that concurrent
teachers do not queue behind one another.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from functools import cache
from typing import Any

from sqlalchemy import BindParameter, ColumnElement, Select, and_, bindparam, func, insert, or_, select, update
from sqlalchemy.orm import Session, lazyload
from sqlalchemy.orm.attributes import set_committed_value

from storage.events import add_event
from storage.feedback import in_scope, scope_params, standing
from storage.models import (
    TERMINAL_STATUSES,
    LabelRecord,
    QueryRecord,
    QueryStatus,
    Run,
    RunStatus,
    utcnow,
)

MAX_LEASES_PER_TEACHER = 3
"""A teacher may hold the pair on screen and the prefetched ones."""


class QueueConflict(Exception):
    """The request contradicts the query's state (HTTP 409)."""


class RunEnded(QueueConflict):
    """Feedback for a run that has ended (HTTP 409)."""


_LOCK_RUN = select(Run.status).where(Run.id == bindparam("run_id")).with_for_update()
_ANSWER = (
    update(QueryRecord)
    .where(
        QueryRecord.id == bindparam("query_id"),
        QueryRecord.status == QueryStatus.LEASED,
        QueryRecord.leased_to == bindparam("user_id"),
    )
    .values(status=QueryStatus.ANSWERED, answered_at=bindparam("now"))
)
"""The answer's compare-and-set: only the query's holder answers it, once."""
_INSERT_LABEL = insert(LabelRecord).returning(LabelRecord)


def lock_open_run(session: Session, run_id: int) -> RunStatus:
    """Lock the run until the transaction ends, for writing feedback to it; returns its status.

    Feedback writes and a learner's completion serialise on this row lock, so a label or a
    demonstration either reaches the learner's final state or is refused (the run has ended):
    never accepted and then left unused. Raises :class:`RunEnded` for an ended run.

    The lock is exclusive, so the teachers of one run also queue behind each other's answers.
    A shared lock (``FOR SHARE``) spares them that wait, at the price of a PostgreSQL multixact
    whenever two hold it; with 20 paced teachers on one run the two measured alike, within
    this machine's spread from run to run (p99 of answer-then-next 51-88 ms either way,
    ``bench/api_latency.py``), so the lock stays the one whose behaviour was known. SQLite
    serialises every write transaction (BEGIN IMMEDIATE) anyway. Only the status is read, as
    this runs on every answer; the row cannot change while it is held.
    """
    # On the session's connection, past the ORM's statement handling: no object is loaded here,
    # and this runs on every answer (as do the other column-only statements of this module).
    status = session.connection().execute(_LOCK_RUN, {"run_id": run_id}).scalar_one()
    if status in TERMINAL_STATUSES:
        raise RunEnded(f"run {run_id} is {status.value}; it takes no more feedback")
    return status


def _mirror(obj: QueryRecord, **values: Any) -> None:
    """The values a conditional UPDATE just wrote, on the loaded object, as committed: setting
    them as attributes would have the ORM write them a second time at flush."""
    for key, value in values.items():
        set_committed_value(obj, key, value)


def _available(now: datetime | BindParameter[datetime]) -> ColumnElement[bool]:
    return or_(
        QueryRecord.status == QueryStatus.PENDING,
        and_(QueryRecord.status == QueryStatus.LEASED, QueryRecord.lease_expires_at < now),
    )


LEASING_STATUSES = (RunStatus.QUEUED, RunStatus.RUNNING)
"""Runs whose pairs are handed to teachers. A pausing, paused or stopping run hands out none
(its leases were released when the admin asked), so nobody labels a run its admin has halted."""


# The two statements of every lease, built once with bound parameters: building a statement
# costs about as much Python as running it, and this runs on every answer of every teacher.
# ``scoped`` is whether the caller names its runs (:run_ids) or may lease from any (admin).
def _leasing_ids(scoped: bool) -> Any:
    cond: ColumnElement[bool] = Run.status.in_(LEASING_STATUSES)
    if scoped:
        cond = and_(cond, in_scope(Run.id))
    return select(Run.id).where(cond).scalar_subquery()


@cache
def _held_statement(scoped: bool) -> Select[int, int, bool]:
    """The teacher's leases on leasing runs, and whether each is unexpired at :now."""
    return (
        select(QueryRecord.id, QueryRecord.run_id, QueryRecord.lease_expires_at >= bindparam("now"))
        .where(
            QueryRecord.leased_to == bindparam("user_id"),
            QueryRecord.status == QueryStatus.LEASED,
            QueryRecord.run_id.in_(_leasing_ids(scoped)),
        )
        .order_by(QueryRecord.priority.desc(), QueryRecord.id)
    )


@cache
def _lease_statement(scoped: bool) -> Any:
    """Lease the highest-priority ready pair to :user_id until :expires, skipping the runs in
    :full and the queries in :exclude; returns the leased row."""
    available = _available(bindparam("now"))
    # PostgreSQL locks the picked row (SKIP LOCKED: concurrent teachers take the next one
    # instead of waiting), so the lease cannot miss; SQLite runs one write transaction at a time.
    pick = (
        select(QueryRecord.id)
        .where(
            QueryRecord.run_id.in_(_leasing_ids(scoped)),
            QueryRecord.run_id.not_in(bindparam("full", expanding=True)),
            QueryRecord.ready.is_(True),
            available,
            QueryRecord.id.not_in(bindparam("exclude", expanding=True)),
        )
        .order_by(QueryRecord.priority.desc(), QueryRecord.id)
        .limit(1)
        .with_for_update(skip_locked=True)
        .scalar_subquery()
    )
    return (
        update(QueryRecord)
        .where(QueryRecord.id == pick, available)
        .values(
            status=QueryStatus.LEASED,
            leased_to=bindparam("user_id"),
            lease_expires_at=bindparam("expires"),
            shown_at=func.coalesce(QueryRecord.shown_at, bindparam("now")),
        )
        .returning(QueryRecord)
        # Its clips are read with their trajectories by whoever shows it (one statement).
        .options(lazyload(QueryRecord.items))
    )


def lease_next(
    session: Session,
    user_id: int,
    run_ids: Sequence[int] | None,
    lease_seconds: float,
    exclude: Sequence[int] = (),
) -> QueryRecord | None:
    """The teacher's next pair: one they already hold (not in ``exclude``), else a new lease
    on the highest-priority ready pair. ``run_ids`` None means every run (admin).

    A teacher holds at most ``MAX_LEASES_PER_TEACHER`` unexpired leases per run, so what they
    left behind on one run (a page closed without a goodbye) never keeps them from another.
    This runs on every answer: two statements in the usual case (the teacher's leases; the pick
    and its lease), each write a compare-and-set."""
    now = utcnow()
    expires = now + timedelta(seconds=lease_seconds)
    scoped = run_ids is not None
    params: dict[str, Any] = {"now": now, "user_id": user_id, **scope_params(run_ids)}
    # One read gives both what the teacher holds and how many unexpired leases per run: an
    # expired lease is anybody's, so it never counts towards the limit.
    mine = session.connection().execute(_held_statement(scoped), params).all()
    skip = set(exclude)
    for qid, _, _ in mine:
        if qid in skip:
            continue
        renewed = session.execute(
            update(QueryRecord)
            .where(QueryRecord.id == qid, QueryRecord.status == QueryStatus.LEASED, QueryRecord.leased_to == user_id)
            .values(lease_expires_at=expires)
            .execution_options(synchronize_session=False)
        )
        if renewed.rowcount == 1:  # type: ignore[attr-defined]
            return session.get(QueryRecord, qid, populate_existing=True)
    live = Counter(run_id for _, run_id, unexpired in mine if unexpired)
    full = [run_id for run_id, n in live.items() if n >= MAX_LEASES_PER_TEACHER]
    return session.scalars(
        _lease_statement(scoped),
        {**params, "expires": expires, "full": full, "exclude": list(exclude)},
        execution_options={"synchronize_session": False},
    ).first()


def release_leases(
    session: Session, user_id: int | None, run_ids: Sequence[int] | None, query_ids: Sequence[int] | None = None
) -> int:
    """Hand leased pairs back to the queue: the teacher's (``user_id``; None: anybody's) in
    ``run_ids`` (None: every run), only ``query_ids`` if given. Returns how many."""
    cond = [QueryRecord.status == QueryStatus.LEASED]
    if user_id is not None:
        cond.append(QueryRecord.leased_to == user_id)
    if run_ids is not None:
        cond.append(QueryRecord.run_id.in_(run_ids))
    if query_ids is not None:
        cond.append(QueryRecord.id.in_(query_ids))
    res = session.execute(
        update(QueryRecord)
        .where(*cond)
        .values(status=QueryStatus.PENDING, leased_to=None, lease_expires_at=None)
        .execution_options(synchronize_session=False)
    )
    return int(res.rowcount)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class AnswerResult:
    label: LabelRecord
    created: bool
    """False when the same answer had already been recorded (idempotent repeat)."""


def answer(
    session: Session,
    query: QueryRecord,
    user_id: int,
    response: dict[str, Any],
    version: int,
    time_taken_ms: int | None,
) -> AnswerResult:
    """Store a response (checked by the caller against the query) given by the query's holder."""
    lock_open_run(session, query.run_id)
    now = utcnow()
    # The compare-and-set first: a query its holder still holds has no standing label (an undo
    # leases it back), so the label lookup is needed only to explain a refusal.
    done = session.connection().execute(_ANSWER, {"query_id": query.id, "user_id": user_id, "now": now})
    if done.rowcount != 1:
        existing = session.scalars(select(LabelRecord).where(LabelRecord.query_id == query.id, standing())).first()
        if existing is not None and existing.user_id == user_id and existing.response == response:
            return AnswerResult(existing, created=False)
        if existing is not None and existing.user_id == user_id:
            raise QueueConflict(f"query {query.id} is already answered differently; undo it first")
        if existing is not None:
            raise QueueConflict(f"query {query.id} was answered by another teacher")
        raise QueueConflict(f"you do not hold query {query.id} (it is {query.status.value}); fetch the next query")
    # An INSERT ... RETURNING, not session.add: the unit of work's flush costs more Python than
    # the rest of the answer.
    rec = session.scalars(
        _INSERT_LABEL,
        [
            {
                "query_id": query.id,
                "run_id": query.run_id,
                "user_id": user_id,
                "response": response,
                "response_version": version,
                "time_taken_ms": time_taken_ms,
                "created_at": now,
            }
        ],
    ).one()
    add_event(session, query.run_id, "label", {"query_id": query.id, "response": response})
    _mirror(query, status=QueryStatus.ANSWERED, answered_at=now)
    return AnswerResult(rec, created=True)


def undo_last(session: Session, user_id: int, run_ids: Sequence[int] | None, lease_seconds: float) -> QueryRecord:
    """Retract the teacher's latest label if the learner has not used it; the pair is leased
    back to the teacher so they can answer it again."""
    q = select(LabelRecord).where(standing(user_id=user_id))
    if run_ids is not None:
        q = q.where(LabelRecord.run_id.in_(run_ids))
    last = session.scalars(q.order_by(LabelRecord.id.desc()).limit(1)).first()
    if last is None:
        raise LookupError("you have no answer to undo")
    now = utcnow()
    retracted = session.execute(
        update(LabelRecord)
        .where(LabelRecord.id == last.id, LabelRecord.used_gen.is_(None), standing())
        .values(retracted_at=now)
        .execution_options(synchronize_session=False)
    )
    if retracted.rowcount != 1:  # type: ignore[attr-defined]
        raise QueueConflict(f"the learner has already used your answer to query {last.query_id}; it cannot be undone")
    session.execute(
        update(QueryRecord)
        .where(QueryRecord.id == last.query_id)
        .values(
            status=QueryStatus.LEASED,
            leased_to=user_id,
            lease_expires_at=now + timedelta(seconds=lease_seconds),
            answered_at=None,
        )
        .execution_options(synchronize_session=False)
    )
    add_event(session, last.run_id, "undo", {"query_id": last.query_id})
    query = session.get(QueryRecord, last.query_id)
    assert query is not None
    session.refresh(query)
    return query


def expire_open_queries(session: Session, run_id: int) -> int:
    """A run ended: its unanswered pairs leave the queue."""
    res = session.execute(
        update(QueryRecord)
        .where(QueryRecord.run_id == run_id, QueryRecord.status.in_([QueryStatus.PENDING, QueryStatus.LEASED]))
        .values(status=QueryStatus.EXPIRED, leased_to=None, lease_expires_at=None)
        .execution_options(synchronize_session=False)
    )
    return int(res.rowcount)  # type: ignore[attr-defined]
