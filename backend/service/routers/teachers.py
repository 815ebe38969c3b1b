"""A run's teachers: invitations (made, listed with each teacher's record, withdrawn), the report
on them, and the admin's answer to the gold gate (release a held teacher's labels to the
learner, or drop them)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, status
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.service.auth import create_user, revoke_user_tokens
from backend.service.deps import AdminDep, SessionDep, get_run_for, valid_id
from backend.service.errors import ERROR_RESPONSES, responses
from backend.service.schemas import InviteIn, InviteOut
from backend.service.teacher_report import HoldActionOut, InvitedOut, TeacherReportOut, invited_rows, teacher_report
from storage.models import Role, Run, RunAccess, utcnow
from storage.queue import release_leases
from storage.teachers import drop_held, release_hold

router = APIRouter(prefix="/runs", tags=["teachers"], responses=ERROR_RESPONSES)


@router.post("/{run_id:int}/invites", status_code=status.HTTP_201_CREATED, summary="Invite a teacher to this run")
def invite(run_id: int, body: InviteIn, session: SessionDep, admin: AdminDep) -> InviteOut:
    run = get_run_for(session, admin, run_id)
    user, token = create_user(session, body.name, Role(body.role))
    session.add(RunAccess(user_id=user.id, run_id=run.id))
    return InviteOut(user_id=user.id, name=user.name, role=user.role, run_id=run.id, token=token)


@router.get("/{run_id:int}/invites", summary="Who is invited to teach this run, each with their record on it")
def list_invites(run_id: int, session: SessionDep, admin: AdminDep) -> list[InvitedOut]:
    return invited_rows(session, get_run_for(session, admin, run_id))


@router.get(
    "/{run_id:int}/teachers/report",
    summary="The run's teachers measured against its true reward: agreement with the oracle, the fitted noise "
    "model, the closest simulated teacher, time per answer, labels used",
)
def report(run_id: int, session: SessionDep, admin: AdminDep) -> TeacherReportOut:
    return teacher_report(session, get_run_for(session, admin, run_id))


@router.delete(
    "/{run_id:int}/invites/{user_id:int}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Withdraw an invitation: the teacher no longer sees this run (their answers stay)",
)
def withdraw_invite(run_id: int, user_id: int, request: Request, session: SessionDep, admin: AdminDep) -> None:
    run = get_run_for(session, admin, run_id)
    access = session.get(RunAccess, (user_id, run.id)) if valid_id(user_id) else None
    if access is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"user {user_id} is not invited to run {run.id}")
    # Kept, marked revoked: the teacher's labels and statistics stay in the run's record.
    access.revoked_at = access.revoked_at or utcnow()
    release_leases(session, user_id, [run.id])
    session.flush()
    # An invitation is its own user: with no run left to teach, its token has no use, so it is
    # revoked (refused from now on) rather than left working.
    live = select(func.count()).where(RunAccess.user_id == user_id, RunAccess.revoked_at.is_(None))
    if session.scalar(live) == 0:
        revoke_user_tokens(session, user_id)
    request.app.state.caller_cache.evict(user_id=user_id)


def _held_access(session: Session, run: Run, user_id: int) -> RunAccess:
    access = session.get(RunAccess, (user_id, run.id)) if valid_id(user_id) else None
    if access is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"user {user_id} is not invited to run {run.id}")
    if access.held_at is None or access.hold_released_at is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"user {user_id}'s labels are not held back on run {run.id}")
    return access


@router.post(
    "/{run_id:int}/invites/{user_id:int}/release",
    summary="Release a teacher the gold gate held: their held labels go to the learner, and the gate no longer applies",
    responses=responses(409),
)
def release_teacher(run_id: int, user_id: int, session: SessionDep, admin: AdminDep) -> HoldActionOut:
    run = get_run_for(session, admin, run_id)
    _held_access(session, run, user_id)
    return HoldActionOut(user_id=user_id, labels=release_hold(session, run.id, user_id))


@router.post(
    "/{run_id:int}/invites/{user_id:int}/drop-held",
    summary="Drop the labels the gold gate held back: kept in the record, never trained on (the hold stays)",
    responses=responses(409),
)
def drop_held_labels(run_id: int, user_id: int, session: SessionDep, admin: AdminDep) -> HoldActionOut:
    run = get_run_for(session, admin, run_id)
    _held_access(session, run, user_id)
    return HoldActionOut(user_id=user_id, labels=drop_held(session, run.id, user_id))
