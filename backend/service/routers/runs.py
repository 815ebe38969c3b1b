"""Runs: create, list, inspect, pause, resume, stop; invitations of teachers."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, status
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.compose import check_config
from backend.learner.config import ConfigError, RunConfig, from_dict, merge_config, to_dict
from backend.service.auth import create_user
from backend.service.deps import AdminDep, CallerDep, SessionDep, get_run_for, visible_run_ids
from backend.service.schemas import (
    TEACHER_LABEL,
    FeedbackCounts,
    InviteIn,
    InviteOut,
    RunCreate,
    RunOut,
)
from storage.events import add_event
from storage.models import (
    TERMINAL_STATUSES,
    DemonstrationRecord,
    LabelRecord,
    QueryRecord,
    QueryStatus,
    Role,
    Run,
    RunAccess,
    RunControl,
    RunStatus,
)
from storage.queue import expire_open_queries

router = APIRouter(prefix="/runs", tags=["runs"])

SERVER_OWNED_FIELDS = ("demo_file", "data_dir", "threads", "device")
"""Config fields the server decides (paths and resources of the worker machines)."""


def build_config(body: RunCreate) -> RunConfig:
    data: dict[str, Any] = {
        "task": body.task,
        "method": body.method.value,
        "demos": body.demos,
        "demo_kind": body.demo_kind.value,
        "steps": body.steps,
        "seed": body.seed,
    }
    if body.config:
        for name in SERVER_OWNED_FIELDS:
            if name in body.config:
                raise ConfigError(f"config.{name}: set by the server, not per run")
        data = merge_config(body.config, data)
    feedback: dict[str, Any] = {"prefs_per_round": body.prefs_per_round, "query_interval": body.query_interval}
    feedback["selection"] = body.query_selection.value if body.query_selection else None
    ldre = {"alpha": body.alpha, "pref_loss": body.pref_loss.value if body.pref_loss else None}
    for section, values in (("feedback", feedback), ("ldre", ldre)):
        given = {k: v for k, v in values.items() if v is not None}
        if given:
            data = merge_config(data, {section: given})
    return check_config(from_dict(RunConfig, data))


def feedback_counts(session: Session, run_id: int) -> FeedbackCounts:
    q = dict(
        session.execute(
            select(QueryRecord.status, func.count()).where(QueryRecord.run_id == run_id).group_by(QueryRecord.status)
        ).all()
    )
    ready = session.scalar(
        select(func.count()).where(
            QueryRecord.run_id == run_id, QueryRecord.status == QueryStatus.PENDING, QueryRecord.ready.is_(True)
        )
    )
    live = (LabelRecord.run_id == run_id) & LabelRecord.retracted_at.is_(None)
    labels = dict(
        session.execute(select(LabelRecord.label, func.count()).where(live).group_by(LabelRecord.label)).all()
    )
    used = session.scalar(select(func.count()).where(live, LabelRecord.used_gen.is_not(None)))
    demos = session.scalar(select(func.count()).where(DemonstrationRecord.run_id == run_id))
    return FeedbackCounts(
        queries_pending=int(q.get(QueryStatus.PENDING, 0)),
        queries_ready=int(ready or 0),
        queries_leased=int(q.get(QueryStatus.LEASED, 0)),
        queries_answered=int(q.get(QueryStatus.ANSWERED, 0)),
        labels={TEACHER_LABEL[k].value: int(v) for k, v in labels.items()},
        labels_used=int(used or 0),
        demonstrations=int(demos or 0),
    )


def run_out(session: Session, run: Run, detail: bool = False) -> RunOut:
    steps = int(run.config.get("steps", 1))
    return RunOut(
        id=run.id,
        name=run.name,
        task=run.task,
        method=run.method,
        status=run.status,
        control=run.control,
        phase=run.phase,
        env_steps=run.env_steps,
        learning_steps=run.learning_steps,
        steps=steps,
        progress=min(1.0, run.learning_steps / steps) if run.status is not RunStatus.COMPLETED else 1.0,
        steps_per_second=run.steps_per_second,
        last_success=run.last_success,
        error=run.error,
        created_at=run.created_at,
        updated_at=run.updated_at,
        heartbeat_at=run.heartbeat_at,
        feedback=feedback_counts(session, run.id),
        config=run.config if detail else None,
    )


@router.post("", status_code=status.HTTP_201_CREATED, summary="Create a run (queued for a worker)")
def create_run(body: RunCreate, session: SessionDep, admin: AdminDep) -> RunOut:
    try:
        cfg = build_config(body)
    except ConfigError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    run = Run(
        name=body.name or f"{cfg.task}-{cfg.method.value}",
        task=cfg.task,
        method=cfg.method.value,
        config=to_dict(cfg),
        owner_id=admin.user.id,
    )
    session.add(run)
    session.flush()
    add_event(session, run.id, "status", {"status": RunStatus.QUEUED.value})
    return run_out(session, run, detail=True)


@router.get("", summary="Runs the caller may see")
def list_runs(session: SessionDep, caller: CallerDep) -> list[RunOut]:
    allowed = visible_run_ids(session, caller)
    q = select(Run).order_by(Run.id.desc())
    if allowed is not None:
        q = q.where(Run.id.in_(allowed))
    return [run_out(session, r) for r in session.scalars(q)]


@router.get("/{run_id}", summary="One run: status, progress, feedback counts, config")
def get_run(run_id: int, session: SessionDep, caller: CallerDep) -> RunOut:
    return run_out(session, get_run_for(session, caller, run_id), detail=True)


def _conflict(run: Run, action: str) -> HTTPException:
    return HTTPException(status.HTTP_409_CONFLICT, f"run {run.id} is {run.status.value}; cannot {action} it")


@router.post("/{run_id}/pause", summary="Checkpoint at the next episode end and release the run")
def pause_run(run_id: int, session: SessionDep, admin: AdminDep) -> RunOut:
    run = get_run_for(session, admin, run_id)
    if run.status is RunStatus.RUNNING:
        run.control = RunControl.PAUSE
    elif run.status is RunStatus.QUEUED:
        run.status = RunStatus.PAUSED
    elif run.status is not RunStatus.PAUSED:
        raise _conflict(run, "pause")
    add_event(session, run.id, "control", {"request": "pause"})
    return run_out(session, run)


@router.post("/{run_id}/resume", summary="Queue a paused run again (it continues from its checkpoint)")
def resume_run(run_id: int, session: SessionDep, admin: AdminDep) -> RunOut:
    run = get_run_for(session, admin, run_id)
    if run.status is RunStatus.PAUSED:
        run.status = RunStatus.QUEUED
    elif run.status in (RunStatus.RUNNING, RunStatus.QUEUED):
        if run.control is RunControl.PAUSE:
            run.control = None
    else:
        raise _conflict(run, "resume")
    add_event(session, run.id, "control", {"request": "resume"})
    return run_out(session, run)


@router.post("/{run_id}/stop", summary="End the run for good (it keeps its checkpoint and data)")
def stop_run(run_id: int, session: SessionDep, admin: AdminDep) -> RunOut:
    run = get_run_for(session, admin, run_id)
    if run.status is RunStatus.RUNNING:
        run.control = RunControl.STOP
    elif run.status in (RunStatus.QUEUED, RunStatus.PAUSED):
        run.status = RunStatus.STOPPED
        expire_open_queries(session, run.id)
        add_event(session, run.id, "status", {"status": RunStatus.STOPPED.value})
    elif run.status in TERMINAL_STATUSES:
        raise _conflict(run, "stop")
    add_event(session, run.id, "control", {"request": "stop"})
    return run_out(session, run)


@router.post("/{run_id}/invites", status_code=status.HTTP_201_CREATED, summary="Invite a teacher to this run")
def invite(run_id: int, body: InviteIn, session: SessionDep, admin: AdminDep) -> InviteOut:
    run = get_run_for(session, admin, run_id)
    user, token = create_user(session, body.name, Role(body.role))
    session.add(RunAccess(user_id=user.id, run_id=run.id))
    return InviteOut(user_id=user.id, name=user.name, role=user.role, run_id=run.id, token=token)
