"""A run's teachers: invitations (made, listed with each teacher's record, withdrawn), and the
admin's answer to the gold gate (release a held teacher's labels to the learner, or drop them)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, status
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.service.auth import create_user, revoke_user_tokens
from backend.service.deps import AdminDep, SessionDep, get_run_for, valid_id
from backend.service.errors import ERROR_RESPONSES, responses
from backend.service.schemas import HoldActionOut, InvitedOut, InviteIn, InviteOut
from backend.service.teacher_fits import teacher_fits, teacher_gold
from storage.models import Role, Run, RunAccess, User, utcnow
from storage.queue import release_leases
from storage.teachers import TeacherStats, drop_held, held_counts, release_hold, teacher_stats

router = APIRouter(prefix="/runs", tags=["teachers"], responses=ERROR_RESPONSES)


@router.post("/{run_id:int}/invites", status_code=status.HTTP_201_CREATED, summary="Invite a teacher to this run")
def invite(run_id: int, body: InviteIn, session: SessionDep, admin: AdminDep) -> InviteOut:
    run = get_run_for(session, admin, run_id)
    user, token = create_user(session, body.name, Role(body.role))
    session.add(RunAccess(user_id=user.id, run_id=run.id))
    return InviteOut(user_id=user.id, name=user.name, role=user.role, run_id=run.id, token=token)


@router.get("/{run_id:int}/invites", summary="Who is invited to teach this run")
def list_invites(run_id: int, session: SessionDep, admin: AdminDep) -> list[InvitedOut]:
    run = get_run_for(session, admin, run_id)
    rows = session.execute(
        select(User, RunAccess).join(RunAccess, RunAccess.user_id == User.id)
        .where(RunAccess.run_id == run.id).order_by(User.id)
    ).all()  # fmt: skip
    stats, fits, gold = teacher_stats(session, run.id), teacher_fits(session, run.id), teacher_gold(session, run.id)
    held = held_counts(session, run.id)
    none = TeacherStats(labels=0, median_ms=None, skip_rate=None, equal_rate=None)
    out = []
    for u, access in rows:
        st = stats.get(u.id, none)
        median = None if st.median_ms is None else round(st.median_ms / 1000, 2)
        out.append(InvitedOut(user_id=u.id, name=u.name, role=u.role, invited_at=access.created_at,
                              revoked_at=access.revoked_at, labels=st.labels, median_seconds=median,
                              skip_rate=st.skip_rate, equal_rate=st.equal_rate, fit=fits.get(u.id),
                              gold=gold.get(u.id), held_at=access.held_at,
                              hold_released_at=access.hold_released_at, held_labels=held.get(u.id, 0)))  # fmt: skip
    return out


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
