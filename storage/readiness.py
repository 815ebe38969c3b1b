"""When a query may be shown: the one rule, whatever made its clips (this round's renderer, an
earlier round's, another worker's).

A query is ready once every one of its clips is rendered. A query with a clip that failed to
render can never be shown, so it leaves the queue rather than wait as "rendering" for ever.
Both are decided here, in SQL over the query's clips (its rows of ``query_items``, however
many: a pair, or k clips of a ranking or rating).
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import timedelta

from sqlalchemy import ColumnElement, bindparam, exists, select, update
from sqlalchemy.orm import Session, aliased

from storage.events import add_event
from storage.models import ClipStatus, QueryItem, QueryRecord, QueryStatus, TrajectoryRecord

RECLAIM_AFTER = timedelta(minutes=2)
"""A clip claimed this long ago by a renderer that has not finished it is taken again."""

OPEN_QUERY_STATUSES = (QueryStatus.PENDING, QueryStatus.LEASED)
"""A query that may still be answered."""

CLIP = aliased(TrajectoryRecord, name="clip")
"""One clip of the query under test, in the conditions below."""


def query_clip_ids(q: QueryRecord) -> list[int]:
    """The trajectories a query shows, in order (left to right)."""
    return [item.trajectory_id for item in q.items]


_QUERY_TRAJECTORIES = (
    select(TrajectoryRecord)
    .join(QueryItem, QueryItem.trajectory_id == TrajectoryRecord.id)
    .where(QueryItem.query_id == bindparam("query_id"))
    .order_by(QueryItem.position)
)


def query_trajectories(session: Session, query_id: int) -> list[TrajectoryRecord]:
    """The trajectories a query shows, in order, in one statement (whether or not the query's
    items are loaded: every pair a teacher is shown goes through here)."""
    return list(session.scalars(_QUERY_TRAJECTORIES, {"query_id": query_id}))


def _clips_where(condition: ColumnElement[bool]) -> ColumnElement[bool]:
    """Some clip of the (outer) query satisfies ``condition`` on the aliased trajectory."""
    return exists().where(QueryItem.query_id == QueryRecord.id, CLIP.id == QueryItem.trajectory_id, condition)


def queries_showing(trajectory_ids: Sequence[int]) -> ColumnElement[bool]:
    """The (outer) query shows one of these trajectories."""
    return QueryRecord.id.in_(select(QueryItem.query_id).where(QueryItem.trajectory_id.in_(list(trajectory_ids))))


def has_clip_to_render(todo: ColumnElement[bool]) -> ColumnElement[bool]:
    """The query has a clip that the renderer may take (``todo``, written over :data:`CLIP`)."""
    return _clips_where(todo)


def settle_queries(
    session: Session, run_id: int | None = None, trajectory_ids: Sequence[int] | None = None
) -> tuple[int, int]:
    """Mark ready the open queries whose clips are all rendered, and expire those with a clip
    that failed; only the run's (``run_id``) or those showing ``trajectory_ids`` if given.
    Returns (made ready, expired)."""
    scope: list[ColumnElement[bool]] = [QueryRecord.ready.is_(False), QueryRecord.status.in_(OPEN_QUERY_STATUSES)]
    if run_id is not None:
        scope.append(QueryRecord.run_id == run_id)
    if trajectory_ids is not None:
        scope.append(queries_showing(trajectory_ids))
    failed = session.execute(
        update(QueryRecord)
        .where(*scope, _clips_where(CLIP.clip_status == ClipStatus.FAILED))
        .values(status=QueryStatus.EXPIRED, leased_to=None, lease_expires_at=None)
        .returning(QueryRecord.id, QueryRecord.run_id)
        .execution_options(synchronize_session=False)
    ).all()
    for query_id, query_run in failed:
        add_event(session, query_run, "query_dropped", {"query_id": query_id, "reason": "a clip failed to render"})
    ready = session.execute(
        update(QueryRecord)
        .where(*scope, ~_clips_where(CLIP.clip_status != ClipStatus.READY))
        .values(ready=True)
        .execution_options(synchronize_session=False)
    )
    return int(ready.rowcount), len(failed)  # type: ignore[attr-defined]
