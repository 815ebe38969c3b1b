"""A run's teachers as the admin reads them: one row per invited teacher (the Teachers card's,
``GET /api/runs/{id}/invites``), and the report around those rows
(``GET /api/runs/{id}/teachers/report``), built here once for both."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.learner.config import FeedbackConfig, FeedbackKind, RunConfig
from backend.service.run_progress import run_config_of
from backend.service.teacher_fits import GoldOut, TeacherFitOut, teacher_measures
from storage.models import Role, Run, RunAccess, User, utcnow
from storage.teachers import TeacherStats, held_counts, teacher_stats


class HoldActionOut(BaseModel):
    user_id: int
    labels: int
    """Labels released to the learner, or dropped."""


class InvitedOut(BaseModel):
    user_id: int
    name: str
    role: Role
    invited_at: datetime
    revoked_at: datetime | None
    """When the invitation was withdrawn (they no longer see the run); null while it stands."""
    labels: int
    """Their labels on this run, less those undone."""
    labels_used: int = 0
    """Of them, those the learner trains on: taken into its preference buffer, less can't tell
    (never a comparison) and gold answers (scored only, unless ``feedback.gold_trains``)."""
    median_seconds: float | None
    """Median time from a query shown to their answer; null before any timed answer."""
    skip_rate: float | None
    """Share of their labels that are "can't tell"; null before any label."""
    equal_rate: float | None
    """Share of their labels that are "equal"."""
    fit: TeacherFitOut | None = None
    """Their answered pairs or rankings against the true returns: agreement with the oracle,
    B-Pref's teacher model fitted (beta, epsilon, position bias), and the closest simulated
    teacher; null before any answer to a pair or a ranking."""
    gold: GoldOut | None = None
    """Their score on the run's gold queries; null before any gold answer."""
    held_at: datetime | None = None
    """When the gold gate held their labels back from the learner; null: not held."""
    hold_released_at: datetime | None = None
    """When the admin released the hold (their labels go to the learner again)."""
    held_labels: int = 0
    """Their labels waiting on the admin: release sends them to the learner, drop keeps them
    out of it for good."""
    dropped_labels: int = 0
    """Held labels the admin dropped: kept in the record, never trained on."""


class TeacherReportOut(BaseModel):
    """The run's people measured against its true reward: per teacher, agreement with the
    oracle, the fitted noise model and its closest simulated teacher, time per answer, labels
    used. Teachers of a run in study mode never see it; the admin always does."""

    run_id: int
    task: str
    method: str
    feedback_kind: FeedbackKind
    """The kind of query the run asks (ratings are not fitted)."""
    clips_per_query: int
    gold_rate: float
    """Share of queries that are gold (0: none)."""
    study_mode: bool
    generated_at: datetime
    teachers: list[InvitedOut]
    """Every teacher invited to the run, in the order invited (withdrawn ones included)."""


def invited_rows(session: Session, run: Run, cfg: RunConfig | None = None) -> list[InvitedOut]:
    """One row per teacher invited to the run, with their record on it."""
    rows = session.execute(
        select(User, RunAccess).join(RunAccess, RunAccess.user_id == User.id)
        .where(RunAccess.run_id == run.id).order_by(User.id)
    ).all()  # fmt: skip
    cfg = cfg or run_config_of(run)
    stats = teacher_stats(session, run.id, gold_trains=cfg is not None and cfg.feedback.gold_trains)
    fits, gold = teacher_measures(session, run.id)
    held = held_counts(session, run.id)
    none = TeacherStats(labels=0, median_ms=None, skip_rate=None, equal_rate=None)
    out = []
    for u, access in rows:
        st = stats.get(u.id, none)
        median = None if st.median_ms is None else round(st.median_ms / 1000, 2)
        out.append(InvitedOut(user_id=u.id, name=u.name, role=u.role, invited_at=access.created_at,
                              revoked_at=access.revoked_at, labels=st.labels, labels_used=st.used,
                              median_seconds=median, skip_rate=st.skip_rate, equal_rate=st.equal_rate,
                              fit=fits.get(u.id), gold=gold.get(u.id), held_at=access.held_at,
                              hold_released_at=access.hold_released_at, held_labels=held.get(u.id, 0),
                              dropped_labels=st.dropped))  # fmt: skip
    return out


def teacher_report(session: Session, run: Run) -> TeacherReportOut:
    cfg = run_config_of(run)
    fb = cfg.feedback if cfg is not None else FeedbackConfig()
    return TeacherReportOut(
        run_id=run.id,
        task=run.task,
        method=run.method,
        feedback_kind=fb.kind,
        clips_per_query=fb.clips_per_query,
        gold_rate=fb.gold_rate,
        study_mode=fb.study_mode,
        generated_at=utcnow(),
        teachers=invited_rows(session, run, cfg),
    )
