"""Metrics time series and the live event stream (server-sent events) of a run."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Request
from fastapi.responses import StreamingResponse
from pydantic import Field
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool

from backend.learner.snapshots import PolicyChoice
from backend.service.deps import BoundedId, CallerDep, EnvStepsParam, SessionDep, SignerDep, get_run_for
from backend.service.errors import ERROR_RESPONSES
from backend.service.schemas import EvaluationClip, MetricPoint, MetricsOut
from backend.service.study import event_shown, hides_truth, series_shown
from storage.feedback import labels_given_over, metric_rows, series_wanted
from storage.models import ClipStatus, EventRecord, MetricRecord, Run, TrajectoryKind, TrajectoryRecord, utcnow

router = APIRouter(prefix="/runs/{run_id:int}", tags=["metrics"], responses=ERROR_RESPONSES)

NEW_BEST = "eval/new_best"
"""1 at each evaluation that became the run's best (``learner/snapshots.py``)."""

LABELS_GIVEN = "feedback/labels_given"
"""The series the server adds: labels the teachers have given (less those undone), counted from
the labels table. ``feedback/labels`` is the learner's: those it holds (it takes a label once its
undo window has passed, and keeps no skips)."""


@router.get("/metrics", summary="Metric time series (eval/, train/, feedback/ names)")
def get_metrics(
    run_id: int,
    session: SessionDep,
    caller: CallerDep,
    name: Annotated[
        list[Annotated[str, Field(max_length=80, pattern=r"^[A-Za-z0-9_]+/[A-Za-z0-9_./-]*$")]] | None,
        Query(max_length=50, description="Series names (eval/success) or prefixes ending in '/' (train/)"),
    ] = None,
    since_env_steps: Annotated[EnvStepsParam, Query()] = -1,
) -> MetricsOut:
    blind = hides_truth(get_run_for(session, caller, run_id), caller)
    rows = metric_rows(session, run_id, name, since_env_steps)
    series: dict[str, list[MetricPoint]] = {}
    for r in rows:
        if blind and not series_shown(r.name):
            continue
        series.setdefault(r.name, []).append(MetricPoint(step=r.step, env_steps=r.env_steps, value=r.value))
    given = LABELS_GIVEN
    if not name or series_wanted(given, name):
        # At the learner's own feedback records, and now: it ends at the run's label count.
        run = session.get(Run, run_id)
        assert run is not None
        anchors = [(r.created_at, r.step, r.env_steps) for r in rows if r.name == "feedback/labels"]
        anchors.append((utcnow(), run.learning_steps, run.env_steps))
        points = [MetricPoint(step=st, env_steps=env, value=float(n)) for st, env, n in
                  labels_given_over(session, run_id, anchors) if env > since_env_steps]  # fmt: skip
        if points:
            series[given] = points
    return MetricsOut(run_id=run_id, series=series)


@router.get(
    "/evaluation-clip",
    summary="The clip of the policy's latest (or best) rendered evaluation rollout (null: none yet)",
)
def evaluation_clip(
    run_id: int,
    request: Request,
    session: SessionDep,
    caller: CallerDep,
    signer: SignerDep,
    which: Annotated[PolicyChoice, Query(description="The latest evaluation's, or the best one's")] = (
        PolicyChoice.LATEST
    ),
) -> EvaluationClip | None:
    blind = hides_truth(get_run_for(session, caller, run_id), caller)
    q = select(TrajectoryRecord).where(
        TrajectoryRecord.run_id == run_id,
        TrajectoryRecord.kind == TrajectoryKind.EVALUATION,
        TrajectoryRecord.clip_status == ClipStatus.READY,
    )
    if which is PolicyChoice.BEST:
        # The evaluation the learner last marked the best (eval/new_best), whose policy
        # "Download best policy" exports.
        best_at = session.scalar(
            select(MetricRecord.env_steps)
            .where(MetricRecord.run_id == run_id, MetricRecord.name == NEW_BEST, MetricRecord.value == 1.0)
            .order_by(MetricRecord.env_steps.desc())
            .limit(1)
        )
        if best_at is None:
            return None
        q = q.where(TrajectoryRecord.env_steps == best_at)
    rec = session.scalars(q.order_by(TrajectoryRecord.id.desc()).limit(1)).first()
    if rec is None:
        return None  # a run that has not been evaluated yet is not missing
    return EvaluationClip(
        trajectory_id=rec.id,
        url=signer.url(request, rec.id, caller.token_id),
        env_steps=rec.env_steps,
        success=None if blind else rec.success,
    )


@router.get(
    "/events",
    summary="Live run events as server-sent events (status, progress, queries, labels, clips, evaluations)",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}},
)
def stream_events(
    run_id: int,
    request: Request,
    session: SessionDep,
    caller: CallerDep,
    last_event_id: Annotated[
        str | None, Header(max_length=40, description="Set by browsers reconnecting (ignored unless an event id)")
    ] = None,
    after: Annotated[
        BoundedId | None,
        Query(description="Only events after this id (else: new ones only)"),
    ] = None,
    timeout: Annotated[float, Query(ge=0, le=86_400, description="End the stream after this long (0: never)")] = 0,
) -> StreamingResponse:
    blind = hides_truth(get_run_for(session, caller, run_id), caller)
    factory = request.app.state.sessionmaker
    resumed = int(last_event_id) if last_event_id and last_event_id.isdigit() and len(last_event_id) < 10 else None
    start = after if after is not None else resumed
    if start is None:
        start = session.scalar(select(EventRecord.id).order_by(EventRecord.id.desc()).limit(1)) or 0

    def fetch(cursor: int) -> list[tuple[int, str, dict[str, Any]]]:
        with factory() as s:
            rows = s.execute(
                select(EventRecord.id, EventRecord.kind, EventRecord.payload)
                .where(EventRecord.run_id == run_id, EventRecord.id > cursor)
                .order_by(EventRecord.id)
                .limit(500)
            ).all()
            return [(int(i), str(k), dict(p)) for i, k, p in rows]

    async def events() -> AsyncIterator[str]:
        cursor = int(start)
        t_end = time.monotonic() + timeout if timeout > 0 else None
        last_send = time.monotonic()
        yield "retry: 2000\n\n"
        while t_end is None or time.monotonic() < t_end:
            if await request.is_disconnected():
                return
            for eid, kind, payload in await run_in_threadpool(fetch, cursor):
                cursor = eid
                shown = event_shown(kind, payload) if blind else payload
                if shown is None:
                    continue
                last_send = time.monotonic()
                yield f"id: {eid}\nevent: {kind}\ndata: {json.dumps(shown)}\n\n"
            if time.monotonic() - last_send > 15:
                last_send = time.monotonic()
                yield ": keep-alive\n\n"  # proxies close idle connections
            await asyncio.sleep(0.5)

    return StreamingResponse(events(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})
