"""Queries: the next one for the calling teacher (a pair, or k clips to rank or rate), answers
(typed responses, checked against their query), undo, release."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, status
from sqlalchemy import select
from sqlalchemy.orm import Session, joinedload

from backend.learner.config import FeedbackKind
from backend.learner.explanation import explanation_from_json
from backend.learner.feedback import (
    RATING_SCALE,
    RESPONSE_VERSION,
    ResponseError,
    check_response,
    response_from_json,
    response_to_json,
)
from backend.learner.trajectory import load_trajectories
from backend.service.auth import ClipSigner
from backend.service.deps import (
    ArtifactsDep,
    BoundedId,
    Caller,
    CallerDep,
    IdText,
    SessionDep,
    SettingsDep,
    SignerDep,
    committed,
    get_run_for,
    valid_id,
    visible_run_ids,
)
from backend.service.errors import ERROR_RESPONSES, responses, unprocessable
from backend.service.run_progress import feedback_flag
from backend.service.schemas import (
    AnsweredNext,
    AnswerIn,
    ClipOut,
    ExplanationOut,
    LabelOut,
    LabelProgress,
    NextQuery,
    QueryOut,
    QueryRewards,
    QueueState,
    ReleasedOut,
    ReleaseIn,
    UndoIn,
)
from backend.settings import Settings
from storage.db import no_flush_wait
from storage.feedback import QueueTally, TeacherProgress, queue_and_progress, teacher_progress
from storage.models import (
    TERMINAL_STATUSES,
    LabelRecord,
    QueryRecord,
    Run,
    TrajectoryRecord,
)
from storage.queue import QueueConflict, answer, lease_next, release_leases, undo_last
from storage.readiness import query_trajectories

router = APIRouter(prefix="/queries", tags=["queries"], responses=ERROR_RESPONSES)
RunFilter = Annotated[IdText | None, Query(description="Only this run")]
ExcludeFilter = Annotated[
    list[BoundedId] | None,
    Query(max_length=100, description="Pairs the client already has (prefetch)"),
]


def _scope(session: Session, caller: Caller, run_id: int | None) -> list[int] | None:
    """The runs a request is about: ``run_id`` if given (and visible), else all visible."""
    if run_id is None:
        return visible_run_ids(session, caller)
    get_run_for(session, caller, run_id)
    return [run_id]


def _clip(request: Request, signer: ClipSigner, rec: TrajectoryRecord, caller: Caller) -> ClipOut:
    oracle = caller.is_oracle
    return ClipOut(
        trajectory_id=rec.id,
        url=signer.url(request, rec.id, caller.token_id),
        length=rec.length,
        true_return=rec.true_return if oracle else None,
        success=rec.success if oracle else None,
    )


def _explanation(session: Session, q: QueryRecord, caller: Caller) -> ExplanationOut | None:
    if q.explanation is None:
        return None
    if not caller.is_admin:
        run = session.get(Run, q.run_id)
        if run is None or not feedback_flag(run, "show_prediction"):
            return None
    e = explanation_from_json(q.explanation)
    return ExplanationOut(rewards=[list(r) for r in e.rewards], spread=None if e.spread is None else
                          [list(x) for x in e.spread], p_first=e.p_first, order=list(e.order),
                          selection=e.selection, score=e.score)  # fmt: skip


def query_out(request: Request, session: Session, signer: ClipSigner, q: QueryRecord, caller: Caller) -> QueryOut:
    clips = query_trajectories(session, q.id)
    return QueryOut(
        id=q.id,
        run_id=q.run_id,
        round=q.round,
        status=q.status,
        kind=FeedbackKind(q.kind),
        clips=[_clip(request, signer, rec, caller) for rec in clips],
        rating_scale=list(RATING_SCALE),
        lease_expires_at=q.lease_expires_at if q.leased_to == caller.user.id else None,
        explanation=_explanation(session, q, caller),
    )


def _queue_state(t: QueueTally) -> QueueState:
    return QueueState(
        ready=t.ready, rendering=t.rendering, rendering_now=t.rendering_now, estimate_seconds=t.estimate_seconds
    )


def _subject_run(session: Session, allowed: list[int] | None, run_id: int | None, q: QueryRecord | None) -> int | None:
    """The run a label page is about (see NextQuery.run_id)."""
    if run_id is not None:
        return run_id
    if q is not None:
        return q.run_id
    open_runs = select(Run.id).where(Run.status.not_in(TERMINAL_STATUSES)).limit(2)
    if allowed is not None:
        open_runs = open_runs.where(Run.id.in_(allowed))
    ids = list(session.scalars(open_runs))
    return ids[0] if len(ids) == 1 else None


def _progress_run(allowed: list[int] | None, run_id: int | None) -> int | None:
    """The run whose latest round a teacher's progress shows: the one asked about, or their
    only one."""
    if run_id is None and allowed is not None and len(allowed) == 1:
        return allowed[0]
    return run_id


def _label_progress(p: TeacherProgress) -> LabelProgress:
    return LabelProgress(labels=p.labels, round=p.round, round_answered=p.round_answered, round_size=p.round_size)


def _progress(session: Session, caller: Caller, allowed: list[int] | None, run_id: int | None) -> LabelProgress:
    return _label_progress(teacher_progress(session, caller.user.id, allowed, _progress_run(allowed, run_id)))


@router.get("/progress", summary="The caller's label count and the progress of the run's latest round")
def progress(session: SessionDep, caller: CallerDep, run_id: RunFilter = None) -> LabelProgress:
    return _progress(session, caller, _scope(session, caller, run_id), run_id)


# The three calls of every answer are async and do their work and commit in one trip to the
# thread pool (``committed``); the work itself is the plain functions below them.
@router.get("/next", summary="Lease the next pair to label (or get the one already held)")
async def next_query(
    request: Request,
    session: SessionDep,
    caller: CallerDep,
    settings: SettingsDep,
    signer: SignerDep,
    run_id: RunFilter = None,
    exclude: ExcludeFilter = None,
) -> NextQuery:
    def work() -> NextQuery:
        no_flush_wait(session)  # a lease lost in a crash returns to the queue: no fsync to wait for
        return _next(request, session, caller, settings, signer, run_id, exclude)

    return await committed(session, work)


def _next(
    request: Request,
    session: Session,
    caller: Caller,
    settings: Settings,
    signer: ClipSigner,
    run_id: int | None,
    exclude: Sequence[int] | None,
) -> NextQuery:
    allowed = _scope(session, caller, run_id)
    q = lease_next(session, caller.user.id, allowed, settings.lease_seconds, exclude or ())
    shown = query_out(request, session, signer, q, caller) if q is not None else None
    of_run = _progress_run(allowed, run_id if run_id is not None or q is None else q.run_id)
    tally, progress = queue_and_progress(session, caller.user.id, allowed, of_run)
    return NextQuery(
        query=shown,
        run_id=_subject_run(session, allowed, run_id, q),
        queue=_queue_state(tally),
        progress=_label_progress(progress),
    )


def _query_for(session: Session, caller: Caller, query_id: int) -> QueryRecord:
    # The query and its clips in one statement: this runs on every answer.
    q = session.get(QueryRecord, query_id, options=[joinedload(QueryRecord.items)]) if valid_id(query_id) else None
    allowed = visible_run_ids(session, caller)
    if q is None or (allowed is not None and q.run_id not in allowed):
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"query {query_id} not found")
    return q


def label_out(rec: LabelRecord) -> LabelOut:
    return LabelOut(
        id=rec.id,
        query_id=rec.query_id,
        run_id=rec.run_id,
        response=rec.response,  # type: ignore[arg-type]  # validated into ResponseIn
        time_taken_ms=rec.time_taken_ms,
        created_at=rec.created_at,
        used=rec.used_gen is not None,
    )


@router.get("/{query_id:int}", summary="One query (its clips)")
def get_query(query_id: int, request: Request, session: SessionDep, caller: CallerDep, signer: SignerDep) -> QueryOut:
    return query_out(request, session, signer, _query_for(session, caller, query_id), caller)


@router.post(
    "/{query_id:int}/answer",
    summary="Answer a held query; repeating the same answer is harmless",
    responses=responses(409),
)
async def answer_query(query_id: int, body: AnswerIn, session: SessionDep, caller: CallerDep) -> LabelOut:
    # The label is committed before this response is sent.
    return await committed(session, lambda: _answer(session, caller, query_id, body))


def _answer(session: Session, caller: Caller, query_id: int, body: AnswerIn) -> LabelOut:
    q = _query_for(session, caller, query_id)
    try:
        response = response_from_json(body.response.model_dump())
        check_response(response, FeedbackKind(q.kind), len(q.items))
    except ResponseError as exc:
        field, _, why = str(exc).partition(": ")
        raise unprocessable(("body", "response", field), f"query {q.id}: {why}") from None
    try:
        result = answer(session, q, caller.user.id, response_to_json(response), RESPONSE_VERSION, body.time_taken_ms)
    except QueueConflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    return label_out(result.label)


@router.post(
    "/{query_id:int}/answer-and-next",
    summary="Answer a held query and lease the next pair, in one round trip",
    responses=responses(409),
)
async def answer_and_next(
    query_id: int,
    body: AnswerIn,
    request: Request,
    session: SessionDep,
    caller: CallerDep,
    settings: SettingsDep,
    signer: SignerDep,
    run_id: RunFilter = None,
    exclude: ExcludeFilter = None,
) -> AnsweredNext:
    def work() -> AnsweredNext:
        label = _answer(session, caller, query_id, body)
        nxt = _next(request, session, caller, settings, signer, run_id, exclude)  # the answer's commit waits
        return AnsweredNext(label=label, next=nxt)

    return await committed(session, work)


@router.post("/undo", summary="Take back your last answer, if the learner has not used it yet",
             responses=responses(409))  # fmt: skip
def undo(request: Request, body: UndoIn, session: SessionDep, caller: CallerDep, settings: SettingsDep,
         signer: SignerDep) -> QueryOut:  # fmt: skip
    allowed = _scope(session, caller, body.run_id)
    try:
        q = undo_last(session, caller.user.id, allowed, settings.lease_seconds)
    except LookupError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    except QueueConflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    return query_out(request, session, signer, q, caller)


@router.post("/release", summary="Hand the pairs you hold back to the queue (you left the label page)")
def release(body: ReleaseIn, session: SessionDep, caller: CallerDep) -> ReleasedOut:
    allowed = _scope(session, caller, body.run_id)
    return ReleasedOut(released=release_leases(session, caller.user.id, allowed, body.query_ids))


@router.get("/{query_id:int}/rewards", summary="Per-step true rewards of each clip (oracle tokens only)")
def query_rewards(query_id: int, session: SessionDep, caller: CallerDep, artifacts: ArtifactsDep) -> QueryRewards:
    if not caller.is_oracle:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "only oracle tokens may read true rewards")
    q = _query_for(session, caller, query_id)
    out = []
    for rec in query_trajectories(session, q.id):
        traj = load_trajectories(artifacts.path(rec.array_path))[0][0]
        out.append([float(r) for r in traj.rewards])
    return QueryRewards(query_id=q.id, clips=out)
