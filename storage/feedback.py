"""The one reading of a run's feedback in the database: which labels stand, what the learner has
not taken yet, and the counts, series and statistics the API shows of them.

A label *stands* until its teacher takes it back (undo); a revoked teacher's labels stand (the
learner may have trained on them, and the Teachers card keeps their record). Every query of
labels here starts from :func:`standing`, so that rule is written once. The queue itself
(leases, answers, undo) is ``queue.py``.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from functools import cache
from typing import Any

from sqlalchemy import BindParameter, ColumnElement, and_, bindparam, case, delete, func, select, true
from sqlalchemy.orm import Session

from storage.models import (
    ClipStatus,
    DemonstrationRecord,
    EventRecord,
    LabelRecord,
    MetricRecord,
    QueryRecord,
    QueryStatus,
    RunAccess,
    TrajectoryRecord,
    utcnow,
)
from storage.readiness import OPEN_QUERY_STATUSES, RECLAIM_AFTER, query_clip_ids


def in_scope(run_id: Any) -> ColumnElement[bool]:
    """``run_id`` among the :run_ids of a statement built once (an expanding parameter, given by
    :func:`scope_params`): the runs a caller may see, for the statements of every request."""
    return run_id.in_(bindparam("run_ids", expanding=True))


def scope_params(run_ids: Sequence[int] | None) -> dict[str, Any]:
    """The :run_ids of :func:`in_scope` (none when the caller sees every run)."""
    return {} if run_ids is None else {"run_ids": list(run_ids)}


def standing(run_id: int | None = None, user_id: int | None = None) -> ColumnElement[bool]:
    """Labels that stand (not taken back), of the run and the teacher if given."""
    cond: ColumnElement[bool] = LabelRecord.retracted_at.is_(None)
    if run_id is not None:
        cond = and_(cond, LabelRecord.run_id == run_id)
    if user_id is not None:
        cond = and_(cond, LabelRecord.user_id == user_id)
    return cond


def held(run_id: int) -> ColumnElement[bool]:
    """Whether the label's teacher is held back on the run (failed the gold gate, not released)."""
    return (
        select(RunAccess.user_id)
        .where(
            RunAccess.run_id == run_id,
            RunAccess.user_id == LabelRecord.user_id,
            RunAccess.held_at.is_not(None),
            RunAccess.hold_released_at.is_(None),
        )
        .exists()
    )


def untaken(run_id: int) -> ColumnElement[bool]:
    """The run's standing labels that no learner state holds yet and that may go to it: not
    dropped by the admin, and not of a teacher held back by the gold gate."""
    return and_(standing(run_id), LabelRecord.used_gen.is_(None), LabelRecord.dropped_at.is_(None), ~held(run_id))


def held_back(run_id: int) -> ColumnElement[bool]:
    """The run's standing labels that wait for the admin: untaken, of a held teacher."""
    return and_(standing(run_id), LabelRecord.used_gen.is_(None), LabelRecord.dropped_at.is_(None), held(run_id))


def untaken_demonstrations(run_id: int) -> ColumnElement[bool]:
    """The run's usable demonstrations (not quarantined) that no learner state holds yet."""
    return and_(
        DemonstrationRecord.run_id == run_id,
        DemonstrationRecord.used_gen.is_(None),
        DemonstrationRecord.rejected_at.is_(None),
    )


def unused_feedback(session: Session, run_id: int) -> int:
    """Labels and demonstrations given to the run that no learner state holds yet."""
    labels = select(func.count()).where(untaken(run_id))
    demos = select(func.count()).where(untaken_demonstrations(run_id))
    return int(session.scalar(labels) or 0) + int(session.scalar(demos) or 0)


@dataclass(frozen=True)
class TeacherProgress:
    """What a teacher has done, counted by the server so that it survives a reload and an undo."""

    labels: int
    """The teacher's live (not retracted) labels on the runs in scope."""
    round: int | None
    """The run's latest round of queries (None: no single run in scope, or no queries yet)."""
    round_answered: int
    """Pairs of that round answered, by anyone."""
    round_size: int
    """Pairs the learner asked in that round."""


@cache
def _progress_statement(scoped: bool, of_run: bool) -> Any:
    """The teacher's (:user_id) standing labels over :run_ids (``scoped``) or all runs and, for
    ``of_run``, :run_id's latest round, its size and its answered pairs: one statement, built
    once (this runs on every /next)."""
    labels = select(func.count()).where(standing(), LabelRecord.user_id == bindparam("user_id"))
    if scoped:
        labels = labels.where(in_scope(LabelRecord.run_id))
    if not of_run:
        return labels
    run: BindParameter[int] = bindparam("run_id")
    latest = select(func.max(QueryRecord.round)).where(QueryRecord.run_id == run).scalar_subquery()
    return select(
        labels.scalar_subquery(),
        latest,
        func.count(),
        func.count(case((QueryRecord.status == QueryStatus.ANSWERED, 1))),
    ).where(QueryRecord.run_id == run, QueryRecord.round == latest)


def teacher_progress(
    session: Session, user_id: int, run_ids: Sequence[int] | None, run_id: int | None
) -> TeacherProgress:
    """The teacher's label count over ``run_ids`` (None: all runs), and the progress of
    ``run_id``'s latest round."""
    stmt = _progress_statement(run_ids is not None, run_id is not None)
    return _progress_of(session.execute(stmt, _progress_params(user_id, run_ids, run_id)).one())


def _progress_params(user_id: int, run_ids: Sequence[int] | None, run_id: int | None) -> dict[str, Any]:
    return {"user_id": user_id, "run_id": run_id, **scope_params(run_ids)}


def _progress_of(row: Sequence[Any]) -> TeacherProgress:
    """A row of :func:`_progress_statement`: the label count, then (of a run) its latest round,
    that round's size and its answered pairs."""
    n_labels = int(row[0] or 0)
    if len(row) == 1 or row[1] is None:
        return TeacherProgress(labels=n_labels, round=None, round_answered=0, round_size=0)
    return TeacherProgress(labels=n_labels, round=int(row[1]), round_answered=int(row[3]), round_size=int(row[2]))


def clips_waiting(session: Session, run_id: int) -> int:
    """The run's open pairs whose clips are not rendered yet (teachers wait for them)."""
    return int(
        session.scalar(
            select(func.count()).where(
                QueryRecord.run_id == run_id,
                QueryRecord.ready.is_(False),
                QueryRecord.status.in_(OPEN_QUERY_STATUSES),
            )
        )
        or 0
    )


def labels_given_over(
    session: Session, run_id: int, anchors: Sequence[tuple[datetime, int, int]]
) -> list[tuple[int, int, int]]:
    """The run's live labels given up to each anchor (its time, learning step, env step), as
    (step, env_steps, count): the teachers' side of the feedback chart, from the labels table
    itself, so that it agrees with the run's label count whatever the learner's metrics say."""
    times = sorted(session.scalars(select(LabelRecord.created_at).where(standing(run_id))))
    return [(step, env, bisect_right(times, at)) for at, step, env in anchors]


@dataclass
class FeedbackTally:
    """What a run was given and where it stands, for the run's page and the runs list."""

    queries: dict[QueryStatus, int] = field(default_factory=dict)
    queries_ready: int = 0
    """Pending queries whose clips are all rendered."""
    responses: dict[tuple[str, str | None], int] = field(default_factory=dict)
    """The standing labels counted by their response's kind and (a preference's) choice."""
    labels_used: int = 0
    demonstrations: int = 0
    demonstrations_rejected: int = 0


def feedback_tallies(session: Session, run_ids: Sequence[int]) -> dict[int, FeedbackTally]:
    """Each run's tally, in a fixed number of grouped queries however many runs are asked for
    (the runs list cost a handful of queries per run)."""
    out = {rid: FeedbackTally() for rid in run_ids}
    if not out:
        return out
    ids = list(out)
    ready = and_(QueryRecord.status == QueryStatus.PENDING, QueryRecord.ready.is_(True))
    for rid, st, n, n_ready in session.execute(
        select(QueryRecord.run_id, QueryRecord.status, func.count(), func.count(case((ready, 1))))
        .where(QueryRecord.run_id.in_(ids))
        .group_by(QueryRecord.run_id, QueryRecord.status)
    ):
        out[rid].queries[QueryStatus(st)] = int(n)
        out[rid].queries_ready += int(n_ready)
    kind, choice = LabelRecord.response["kind"].as_string(), LabelRecord.response["choice"].as_string()
    used = func.count(case((LabelRecord.used_gen.is_not(None), 1)))
    for rid, k, c, n, n_used in session.execute(
        select(LabelRecord.run_id, kind, choice, func.count(), used)
        .where(standing(), LabelRecord.run_id.in_(ids))
        .group_by(LabelRecord.run_id, kind, choice)
    ):
        out[rid].responses[(str(k), None if c is None else str(c))] = int(n)
        out[rid].labels_used += int(n_used)
    rejected = DemonstrationRecord.rejected_at.is_not(None)
    for rid, is_rejected, n in session.execute(
        select(DemonstrationRecord.run_id, rejected, func.count())
        .where(DemonstrationRecord.run_id.in_(ids))
        .group_by(DemonstrationRecord.run_id, rejected)
    ):
        if is_rejected:
            out[rid].demonstrations_rejected = int(n)
        else:
            out[rid].demonstrations = int(n)
    return out


def feedback_tally(session: Session, run_id: int) -> FeedbackTally:
    return feedback_tallies(session, [run_id])[run_id]


@dataclass(frozen=True)
class QueueTally:
    ready: int
    """Pending queries ready to be shown."""
    rendering: int
    """Open queries with a clip still to render."""
    rendering_now: int
    """Clips a renderer is working on now."""
    estimate_seconds: float | None
    """Until the next query is ready (None: one is ready, or none is being made)."""


@cache
def _tally_statement(scoped: bool) -> Any:
    """Pending ready queries and open ones with a clip to render, over :run_ids (``scoped``) or
    every run; built once, as this runs on every /next."""
    open_ = QueryRecord.status.in_(OPEN_QUERY_STATUSES)
    counts = select(
        func.count(case((and_(QueryRecord.status == QueryStatus.PENDING, QueryRecord.ready.is_(True)), 1))),
        func.count(case((and_(open_, QueryRecord.ready.is_(False)), 1))),
    ).where(open_)
    return counts.where(in_scope(QueryRecord.run_id)) if scoped else counts


def queue_tally(session: Session, run_ids: Sequence[int] | None) -> QueueTally:
    """The queue over ``run_ids`` (None: every run), as a teacher waiting for a query sees it."""
    row = session.execute(_tally_statement(run_ids is not None), scope_params(run_ids)).one()
    return _tally_of(session, run_ids, int(row[0]), int(row[1]))


def queue_and_progress(
    session: Session, user_id: int, run_ids: Sequence[int] | None, run_id: int | None
) -> tuple[QueueTally, TeacherProgress]:
    """:func:`queue_tally` and :func:`teacher_progress` in one statement (both are on every
    /next); a queue still rendering is then looked into further, as by :func:`queue_tally`."""
    stmt = _queue_and_progress_statement(run_ids is not None, run_id is not None)
    row = session.connection().execute(stmt, _progress_params(user_id, run_ids, run_id)).one()
    return _tally_of(session, run_ids, int(row[0]), int(row[1])), _progress_of(row[2:])


@cache
def _queue_and_progress_statement(scoped: bool, of_run: bool) -> Any:
    # Both are one-row aggregates: joined on nothing, one row, the tally's columns first.
    tally, progress = _tally_statement(scoped).subquery(), _progress_statement(scoped, of_run).subquery()
    return select(tally, progress).select_from(tally.join(progress, true()))


def _tally_of(session: Session, run_ids: Sequence[int] | None, ready: int, rendering: int) -> QueueTally:
    """The tally of ``ready`` and ``rendering`` queries, with, while clips render, how many are
    being rendered now and an estimate of the wait."""
    estimate, now_rendering = None, 0
    if rendering:
        busy = select(func.count()).where(
            TrajectoryRecord.clip_status == ClipStatus.RENDERING,
            TrajectoryRecord.clip_claimed_at >= utcnow() - RECLAIM_AFTER,
        )
        if run_ids is not None:
            busy = busy.where(TrajectoryRecord.run_id.in_(run_ids))
        now_rendering = int(session.scalar(busy) or 0)
    if rendering and not ready:
        # Recent clip times, and the clips still to go for the next query.
        q = select(EventRecord.payload).where(EventRecord.kind == "clip").order_by(EventRecord.id.desc()).limit(10)
        if run_ids is not None:
            q = q.where(EventRecord.run_id.in_(run_ids))
        times = [float(p.get("seconds", 0.0)) for p in session.scalars(q)]
        per_clip = sum(times) / len(times) if times else 2.0
        nxt = session.scalars(
            select(QueryRecord)
            .where(QueryRecord.status == QueryStatus.PENDING, QueryRecord.ready.is_(False))
            .where(QueryRecord.run_id.in_(run_ids) if run_ids is not None else true())
            .order_by(QueryRecord.priority.desc(), QueryRecord.id)
            .limit(1)
        ).first()
        todo = 2
        if nxt is not None:
            todo = int(
                session.scalar(
                    select(func.count()).where(
                        TrajectoryRecord.id.in_(query_clip_ids(nxt)),
                        TrajectoryRecord.clip_status != ClipStatus.READY,
                    )
                )
                or 0
            )
        estimate = round(per_clip * max(todo, 1), 2)
    return QueueTally(ready=ready, rendering=rendering, rendering_now=now_rendering, estimate_seconds=estimate)


def delete_untaken_demonstration(session: Session, demo_id: int) -> bool:
    """Delete the upload unless a learner has taken it; compare-and-set, so that a worker taking
    it at this moment wins cleanly. Returns whether it was deleted."""
    gone = session.execute(
        delete(DemonstrationRecord).where(DemonstrationRecord.id == demo_id, DemonstrationRecord.used_gen.is_(None))
    )
    return bool(gone.rowcount == 1)  # type: ignore[attr-defined]


def metric_rows(session: Session, run_id: int, names: Sequence[str] | None, since_env_steps: int) -> list[MetricRecord]:
    """The run's metric rows after ``since_env_steps``, in order; ``names`` are series names or
    prefixes ending in '/' (None: all)."""
    q = select(MetricRecord).where(MetricRecord.run_id == run_id, MetricRecord.env_steps > since_env_steps)
    rows = session.scalars(q.order_by(MetricRecord.env_steps, MetricRecord.id)).all()
    if not names:
        return list(rows)
    return [r for r in rows if series_wanted(r.name, names)]


def series_wanted(name: str, names: Sequence[str]) -> bool:
    return any(name == n or (n.endswith("/") and name.startswith(n)) for n in names)


@dataclass(frozen=True)
class TeachingRows:
    """What a run's teaching dataset is made of (``backend/teaching_data/service_run.py``): its
    stored trajectories, demonstrations and standing answers, in id order."""

    trajectories: list[TrajectoryRecord]
    demonstrations: list[DemonstrationRecord]
    answers: list[tuple[LabelRecord, QueryRecord]]
    """Each standing label with its query (whose ``items`` are its clips, in the order shown)."""


def teaching_rows(session: Session, run_id: int) -> TeachingRows:
    """Read in three statements, then detached from the session's identity map by the caller as
    it likes: a run's rows are metadata (the arrays stay in the artifact store)."""
    trajectories = list(
        session.scalars(select(TrajectoryRecord).where(TrajectoryRecord.run_id == run_id).order_by(TrajectoryRecord.id))
    )
    demonstrations = list(
        session.scalars(
            select(DemonstrationRecord)
            .where(DemonstrationRecord.run_id == run_id, DemonstrationRecord.rejected_at.is_(None))
            .order_by(DemonstrationRecord.id)
        )
    )
    answers = [
        (label, query)
        for label, query in session.execute(
            select(LabelRecord, QueryRecord)
            .join(QueryRecord, QueryRecord.id == LabelRecord.query_id)
            .where(standing(run_id))
            .order_by(LabelRecord.id)
        ).tuples()
    ]
    return TeachingRows(trajectories, demonstrations, answers)
