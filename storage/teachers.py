"""The teachers of a run, as the Teachers card and the gold gate read them: each one's
statistics, their answers against the true returns (pairs for the noise fit, gold queries for
the accuracy), and the holds of the gold gate. Which labels stand and which go to the learner is
``feedback.py``'s (``standing``, ``untaken``, ``held_back``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, select, true, update
from sqlalchemy.orm import Session

from storage.feedback import held_back, standing
from storage.models import (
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
    used: int = 0
    """Of the live labels, those the learner trains on: taken into its preference buffer, less
    can't tell (never a comparison) and gold answers (scored only, unless the run's
    ``feedback.gold_trains``)."""
    dropped: int = 0
    """Held back by the gold gate and dropped by the admin: never trained on."""


def teacher_stats(session: Session, run_id: int, gold_trains: bool = False) -> dict[int, TeacherStats]:
    """Per teacher (user id) of the run, over their live labels."""
    rows = session.execute(
        select(
            LabelRecord.user_id,
            LabelRecord.response,
            LabelRecord.time_taken_ms,
            LabelRecord.used_gen.is_not(None),
            LabelRecord.dropped_at.is_not(None),
            QueryRecord.gold,
        )
        .join(QueryRecord, QueryRecord.id == LabelRecord.query_id)
        .where(standing(run_id))
    ).all()
    by_user: dict[int, list[tuple[dict[str, Any], int | None, bool, bool, bool]]] = {}
    for user_id, response, ms, taken, dropped, gold in rows:
        by_user.setdefault(int(user_id), []).append((response, ms, bool(taken), bool(dropped), bool(gold)))
    out = {}
    for user_id, labels in by_user.items():
        times = sorted(ms for _, ms, *_ in labels if ms is not None)
        n = len(labels)
        median = None
        if times:
            mid = len(times) // 2
            median = float(times[mid]) if len(times) % 2 else (times[mid - 1] + times[mid]) / 2
        out[user_id] = TeacherStats(
            labels=n,
            median_ms=median,
            skip_rate=sum(r.get("kind") == "cant_tell" for r, *_ in labels) / n,
            equal_rate=sum(r.get("choice") == "equal" for r, *_ in labels) / n,
            used=sum(
                taken and r.get("kind") != "cant_tell" and (gold_trains or not gold) for r, _, taken, _, gold in labels
            ),
            dropped=sum(dropped for *_, dropped, _ in labels),
        )
    return out


@dataclass(frozen=True)
class AnsweredQuery:
    """One standing answer to a query, with the true return of each clip shown."""

    kind: str
    """The query's feedback kind (``preference``, ``ranking``, ``rating``)."""
    gold: bool
    """A gold query (scored, not trained on unless the run says so)."""
    returns: list[float]
    """True return of each clip, in the order shown."""
    response: dict[str, Any]
    """The response's JSON."""


def answered_queries(
    session: Session, run_id: int, *, gold: bool | None = None, user_ids: Sequence[int] | None = None
) -> dict[int, list[AnsweredQuery]]:
    """Per teacher (user id; only these if given), their standing answers to the run's queries
    (gold ones only, or none of them, if ``gold`` says so), in the order given: what the fit of a
    teacher's noise and the gold score read. One statement."""
    rows = session.execute(
        select(
            LabelRecord.user_id,
            LabelRecord.id,
            LabelRecord.response,
            QueryRecord.kind,
            QueryRecord.gold,
            TrajectoryRecord.true_return,
        )
        .join(QueryRecord, QueryRecord.id == LabelRecord.query_id)
        .join(QueryItem, QueryItem.query_id == QueryRecord.id)
        .join(TrajectoryRecord, TrajectoryRecord.id == QueryItem.trajectory_id)
        .where(standing(run_id))
        .where(QueryRecord.gold.is_(gold) if gold is not None else true())
        .where(LabelRecord.user_id.in_(user_ids) if user_ids is not None else true())
        .order_by(LabelRecord.id, QueryItem.position)
    ).all()
    by_label: dict[int, tuple[int, AnsweredQuery]] = {}
    for user_id, label_id, response, kind, is_gold, ret in rows:
        answer = AnsweredQuery(kind, bool(is_gold), [], response)
        by_label.setdefault(label_id, (int(user_id), answer))[1].returns.append(float(ret))
    out: dict[int, list[AnsweredQuery]] = {}
    for user_id, answer in by_label.values():
        out.setdefault(user_id, []).append(answer)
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
