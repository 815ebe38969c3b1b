"""The teachers of a run, as the Teachers card and the gold gate read them: each one's
statistics, their answers against the true returns (pairs for the noise fit, gold queries for
the accuracy), and the holds of the gold gate. Which labels stand and which go to the learner is
``feedback.py``'s (``standing``, ``untaken``, ``held_back``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, func, select, true, update
from sqlalchemy.orm import Session, aliased

from storage.feedback import held_back, standing
from storage.models import (
    PREFERENCE_KIND,
    LabelRecord,
    QueryItem,
    QueryRecord,
    RunAccess,
    TrajectoryRecord,
    utcnow,
)


@dataclass(frozen=True)
class TeacherStats:
    """How one teacher labels a run: what an admin checks before trusting their answers."""

    labels: int
    """Live (not retracted) labels."""
    median_ms: float | None
    """Median time from a pair shown to its answer."""
    skip_rate: float | None
    equal_rate: float | None


def teacher_stats(session: Session, run_id: int) -> dict[int, TeacherStats]:
    """Per teacher (user id) of the run, over their live labels."""
    rows = session.execute(
        select(LabelRecord.user_id, LabelRecord.response, LabelRecord.time_taken_ms).where(standing(run_id))
    ).all()
    by_user: dict[int, list[tuple[dict[str, Any], int | None]]] = {}
    for user_id, response, ms in rows:
        by_user.setdefault(int(user_id), []).append((response, ms))
    out = {}
    for user_id, labels in by_user.items():
        times = sorted(ms for _, ms in labels if ms is not None)
        n = len(labels)
        median = None
        if times:
            mid = len(times) // 2
            median = float(times[mid]) if len(times) % 2 else (times[mid - 1] + times[mid]) / 2
        out[user_id] = TeacherStats(
            labels=n,
            median_ms=median,
            skip_rate=sum(r.get("kind") == "cant_tell" for r, _ in labels) / n,
            equal_rate=sum(r.get("choice") == "equal" for r, _ in labels) / n,
        )
    return out


def judged_pairs(session: Session, run_id: int) -> dict[int, list[tuple[float, dict[str, Any]]]]:
    """Per teacher (user id), their standing answers to the run's pairs, as (true return of the
    first clip minus the second's, the response's JSON) in the order given: what a fit of the
    teacher's noise reads. Only the two-clip preference queries; one statement."""
    first, second = aliased(QueryItem), aliased(QueryItem)
    r1, r2 = aliased(TrajectoryRecord), aliased(TrajectoryRecord)
    rows = session.execute(
        select(LabelRecord.user_id, r1.true_return - r2.true_return, LabelRecord.response)
        .join(QueryRecord, QueryRecord.id == LabelRecord.query_id)
        .join(first, and_(first.query_id == QueryRecord.id, first.position == 0))
        .join(second, and_(second.query_id == QueryRecord.id, second.position == 1))
        .join(r1, r1.id == first.trajectory_id)
        .join(r2, r2.id == second.trajectory_id)
        .where(standing(run_id), QueryRecord.kind == PREFERENCE_KIND)
        .order_by(LabelRecord.id)
    ).all()
    out: dict[int, list[tuple[float, dict[str, Any]]]] = {}
    for user_id, margin, response in rows:
        out.setdefault(int(user_id), []).append((float(margin), response))
    return out


def gold_answers(
    session: Session, run_id: int, user_ids: Sequence[int] | None = None
) -> dict[int, list[tuple[list[float], dict[str, Any]]]]:
    """Per teacher (user id; only these if given), their standing answers to the run's gold
    queries, as (the clips' true returns in the order shown, the response's JSON), in order."""
    rows = session.execute(
        select(
            LabelRecord.user_id, LabelRecord.id, LabelRecord.response, QueryItem.position, TrajectoryRecord.true_return
        )
        .join(QueryRecord, QueryRecord.id == LabelRecord.query_id)
        .join(QueryItem, QueryItem.query_id == QueryRecord.id)
        .join(TrajectoryRecord, TrajectoryRecord.id == QueryItem.trajectory_id)
        .where(standing(run_id), QueryRecord.gold.is_(True))
        .where(LabelRecord.user_id.in_(user_ids) if user_ids is not None else true())
        .order_by(LabelRecord.id, QueryItem.position)
    ).all()
    by_label: dict[int, tuple[int, dict[str, Any], list[float]]] = {}
    for user_id, label_id, response, _, ret in rows:
        by_label.setdefault(label_id, (int(user_id), response, []))[2].append(float(ret))
    out: dict[int, list[tuple[list[float], dict[str, Any]]]] = {}
    for user_id, response, returns in by_label.values():
        out.setdefault(user_id, []).append((returns, response))
    return out


def hold_teachers(session: Session, run_id: int, user_ids: Sequence[int]) -> list[int]:
    """Hold these teachers' labels back from the learner (the gold gate); a teacher already held,
    or whose hold the admin released, is left as is. Returns those newly held."""
    if not user_ids:
        return []
    rows = session.execute(
        update(RunAccess)
        .where(
            RunAccess.run_id == run_id,
            RunAccess.user_id.in_(user_ids),
            RunAccess.held_at.is_(None),
            RunAccess.hold_released_at.is_(None),
        )
        .values(held_at=utcnow())
        .returning(RunAccess.user_id)
    ).all()
    return sorted(int(r[0]) for r in rows)


def release_hold(session: Session, run_id: int, user_id: int) -> int:
    """The admin trusts the teacher after all: their held labels go to the learner at its next
    update, and the gate no longer applies to them on this run. Returns the labels released."""
    n = int(session.scalar(select(func.count()).where(held_back(run_id), LabelRecord.user_id == user_id)) or 0)
    session.execute(
        update(RunAccess)
        .where(RunAccess.run_id == run_id, RunAccess.user_id == user_id, RunAccess.held_at.is_not(None))
        .values(hold_released_at=utcnow())
    )
    return n


def drop_held(session: Session, run_id: int, user_id: int) -> int:
    """The admin drops the teacher's held labels: kept for the record, never trained on. The
    hold stays, so later labels wait too. Returns the labels dropped."""
    ids = select(LabelRecord.id).where(held_back(run_id), LabelRecord.user_id == user_id)
    result = session.execute(update(LabelRecord).where(LabelRecord.id.in_(ids)).values(dropped_at=utcnow()))
    return int(result.rowcount or 0)  # type: ignore[attr-defined]


def held_counts(session: Session, run_id: int) -> dict[int, int]:
    """Per teacher (user id), their labels held back on the run."""
    rows = session.execute(
        select(LabelRecord.user_id, func.count()).where(held_back(run_id)).group_by(LabelRecord.user_id)
    ).all()
    return {int(u): int(n) for u, n in rows}
