"""Runs: create, list, inspect, pause, resume, stop; invitations of teachers."""

from __future__ import annotations

import enum
import json
from dataclasses import replace
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, status
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.compose import SERVICE_DATASET, SERVICE_UPLOAD, check_config
from backend.envs.goals import goal_of
from backend.learner.algorithms import method_info
from backend.learner.config import ConfigError, RunConfig, from_dict, to_dict
from backend.learner.feedback import tally_key_of
from backend.service.deps import (
    AdminDep,
    ArtifactsDep,
    BoundedId,
    Caller,
    CallerDep,
    RunsPageLimit,
    SessionDep,
    SettingsDep,
    get_run_for,
    visible_run_ids,
)
from backend.service.errors import ERROR_RESPONSES, config_error, responses, unprocessable
from backend.service.run_progress import demonstrations_refused, phase_progress, run_config_of
from backend.service.schemas import (
    NOT_IN_CONFIG,
    RUNS_PAGE,
    TOP_LEVEL_FIELDS,
    TOP_LEVEL_OF,
    FeedbackCounts,
    RunCreate,
    RunOut,
    RunPage,
)
from backend.service.study import hides_truth
from backend.settings import run_config_for_worker
from backend.warm_start import choose_seed
from storage.artifacts import ArtifactStore
from storage.events import add_event
from storage.feedback import FeedbackTally, feedback_tallies, feedback_tally
from storage.models import (
    QueryStatus,
    Run,
    RunStatus,
)
from storage.run_states import RunAction, TransitionRefused, allowed_actions, request
from storage.runs import seeds_taken_for_new_run

router = APIRouter(prefix="/runs", tags=["runs"], responses=ERROR_RESPONSES)


def _dig(data: dict[str, Any], path: str) -> tuple[dict[str, Any], str]:
    """The table holding dotted ``path`` (created if missing), and the path's last name."""
    *sections, leaf = path.split(".")
    for sec in sections:
        data = data.setdefault(sec, {}) if isinstance(data.get(sec, {}), dict) else {}
    return data, leaf


def _holds(data: dict[str, Any], path: str) -> bool:
    *sections, leaf = path.split(".")
    for sec in sections:
        nxt = data.get(sec)
        if not isinstance(nxt, dict):
            return False
        data = nxt
    return leaf in data


def build_config(body: RunCreate) -> RunConfig:
    """``config`` with the top-level fields that were given laid over it. A field has one place:
    the top-level ones and the server's own are refused inside ``config``."""
    data: dict[str, Any] = json.loads(json.dumps(body.config or {}))  # a deep copy
    for name in sorted(NOT_IN_CONFIG):
        if _holds(data, name):
            twin = TOP_LEVEL_OF.get(name)
            why = f"give it as the top-level field {twin}" if twin else "set by the server, not per run"
            raise ConfigError(f"{name}: {why}")
    for attr in body.model_fields_set & set(TOP_LEVEL_FIELDS):
        value = getattr(body, attr)
        if value is None:
            continue
        section, leaf = _dig(data, TOP_LEVEL_FIELDS[attr])
        section[leaf] = value.value if isinstance(value, enum.Enum) else value
    return check_config(from_dict(RunConfig, data))


def config_error_loc(exc: ConfigError) -> HTTPException:
    """A 422 at the field the caller wrote (or whose default applied): ``body.alpha`` for the
    top-level ones, else under ``body.config``."""
    field = str(exc).partition(": ")[0]
    top = TOP_LEVEL_OF.get(field)
    if top is not None and not str(exc).endswith(f"top-level field {top}"):
        return config_error(ConfigError(str(exc).replace(field, top, 1)))
    return config_error(exc, ("body", "config"))


def demos_at_start(cfg: RunConfig | None) -> int:
    return cfg.demos if cfg is not None and method_info(cfg.method).uses_demonstrations else 0


def feedback_counts(t: FeedbackTally, at_start: int = 0) -> FeedbackCounts:
    labels: dict[str, int] = {}
    for (kind, choice), n in t.responses.items():
        key = tally_key_of(kind, choice)
        labels[key] = labels.get(key, 0) + n
    return FeedbackCounts(
        queries_pending=t.queries.get(QueryStatus.PENDING, 0),
        queries_ready=t.queries_ready,
        queries_leased=t.queries.get(QueryStatus.LEASED, 0),
        queries_answered=t.queries.get(QueryStatus.ANSWERED, 0),
        labels=labels,
        labels_used=t.labels_used,
        demonstrations=t.demonstrations,
        demonstrations_rejected=t.demonstrations_rejected,
        demonstrations_at_start=at_start,
    )


def public_error(error: str | None) -> str | None:
    """What a teacher sees of a run's error: one sentence, no paths, SQL or tracebacks."""
    return None if error is None else "The run stopped because of an error; the admin can see the details."


def run_out(
    session: Session, run: Run, caller: Caller, detail: bool = False, tally: FeedbackTally | None = None
) -> RunOut:
    steps = int(run.config.get("steps", 1))
    cfg = run_config_of(run)
    where = phase_progress(run, cfg)
    blind = hides_truth(run, caller)
    return RunOut(
        id=run.id,
        name=run.name,
        task=run.task,
        method=run.method,
        status=run.status,
        actions=allowed_actions(run.status),
        phase=run.phase,
        instructions=run.instructions or goal_of(run.task),
        phase_label=where.phase,
        phase_done=where.done,
        phase_planned=where.planned,
        seconds_left=where.seconds_left,
        env_steps=run.env_steps,
        learning_steps=run.learning_steps,
        steps=steps,
        progress=min(1.0, run.learning_steps / steps) if run.status is not RunStatus.COMPLETED else 1.0,
        steps_per_second=run.steps_per_second,
        last_success=None if blind else run.last_success,
        error=run.error if caller.is_admin else public_error(run.error),
        created_at=run.created_at,
        updated_at=run.updated_at,
        heartbeat_at=run.heartbeat_at,
        demonstrations_refused=demonstrations_refused(run),
        feedback=feedback_counts(tally or feedback_tally(session, run.id), demos_at_start(cfg)),
        config=run.config if detail and not blind else None,
    )


def _uploaded_dataset(dataset_id: str, task: str, body: RunCreate, artifacts: ArtifactStore) -> str:
    """``init_from`` for a dataset uploaded to the service, whose card names this task."""
    from backend.teaching_data.hf import DatasetError, read_card

    if body.init_from is not None:
        raise unprocessable(("body", "init_from_dataset"), "give init_from (a run) or init_from_dataset, not both")
    try:
        card = read_card(artifacts.datasets_dir() / dataset_id)
    except DatasetError:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"init_from_dataset: {dataset_id} does not exist") from None
    if card["task"] != task:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"init_from_dataset: {dataset_id} teaches {card['task']}, this run's task is {task}",
        )
    return f"{SERVICE_UPLOAD}{dataset_id}"


@router.post(
    "", status_code=status.HTTP_201_CREATED, summary="Create a run (queued for a worker)", responses=responses(409)
)
def create_run(
    body: RunCreate, session: SessionDep, admin: AdminDep, settings: SettingsDep, artifacts: ArtifactsDep
) -> RunOut:
    try:
        cfg = build_config(body)
    except ConfigError as exc:
        raise config_error_loc(exc) from None
    if body.init_from is not None:
        # What the field names is missing (404) or teaches another task (409): the request
        # itself is well-formed, the service's state decides.
        source = session.get(Run, body.init_from)
        if source is None:
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"init_from: run {body.init_from} does not exist")
        if source.task != cfg.task:
            raise HTTPException(
                status.HTTP_409_CONFLICT,
                f"init_from: run {body.init_from} teaches {source.task}, this run's task is {cfg.task}",
            )
        cfg = replace(cfg, init_from=f"{SERVICE_DATASET}{body.init_from}")
    if body.init_from_dataset is not None:
        cfg = replace(cfg, init_from=_uploaded_dataset(body.init_from_dataset, cfg.task, body, artifacts))
    if getattr(body, "seed", None) is None:
        # No seed asked for: one whose pre-training is cached, so that the first pair comes soon.
        on_worker = run_config_for_worker(to_dict(cfg), settings)
        cfg = replace(cfg, seed=choose_seed(on_worker, seeds_taken_for_new_run(session, cfg.task)))
    run = Run(
        name=body.name or f"{cfg.task}-{cfg.method.value}",
        instructions=body.instructions.strip() if body.instructions and body.instructions.strip() else None,
        task=cfg.task,
        method=cfg.method.value,
        config=to_dict(cfg),
        owner_id=admin.user.id,
    )
    session.add(run)
    session.flush()
    add_event(session, run.id, "status", {"status": RunStatus.QUEUED.value})
    return run_out(session, run, admin, detail=True)


@router.get("", summary="Runs the caller may see, newest first, a page at a time")
def list_runs(
    session: SessionDep,
    caller: CallerDep,
    limit: Annotated[RunsPageLimit, Query(description="Runs per page")] = RUNS_PAGE,
    before: Annotated[BoundedId | None, Query(description="The `next_before` of the page before")] = None,
) -> RunPage:
    allowed = visible_run_ids(session, caller)
    q = select(Run).order_by(Run.id.desc()).limit(limit + 1)
    if allowed is not None:
        q = q.where(Run.id.in_(allowed))
    if before is not None:
        q = q.where(Run.id < before)
    runs = list(session.scalars(q))
    more = len(runs) > limit
    runs = runs[:limit]
    tallies = feedback_tallies(session, [r.id for r in runs])
    return RunPage(
        runs=[run_out(session, r, caller, tally=tallies[r.id]) for r in runs],
        next_before=runs[-1].id if more else None,
    )


@router.get("/{run_id:int}", summary="One run: status, progress, feedback counts, config")
def get_run(run_id: int, session: SessionDep, caller: CallerDep) -> RunOut:
    return run_out(session, get_run_for(session, caller, run_id), caller, detail=True)


def _act(run_id: int, action: RunAction, session: Session, admin: Caller) -> RunOut:
    run = get_run_for(session, admin, run_id)
    try:
        request(session, run, action)
    except TransitionRefused as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    return run_out(session, run, admin)


_ACTION_RESPONSES = responses(409)


@router.post("/{run_id:int}/pause", summary="Checkpoint after the current step and release the run (pausing, then "
             "paused)", responses=_ACTION_RESPONSES)  # fmt: skip
def pause_run(run_id: int, session: SessionDep, admin: AdminDep) -> RunOut:
    return _act(run_id, RunAction.PAUSE, session, admin)


@router.post("/{run_id:int}/resume", summary="Queue a paused run again (it continues from its checkpoint)",
             responses=_ACTION_RESPONSES)  # fmt: skip
def resume_run(run_id: int, session: SessionDep, admin: AdminDep) -> RunOut:
    return _act(run_id, RunAction.RESUME, session, admin)


@router.post("/{run_id:int}/stop", summary="End the run for good (it keeps its checkpoint and data)",
             responses=_ACTION_RESPONSES)  # fmt: skip
def stop_run(run_id: int, session: SessionDep, admin: AdminDep) -> RunOut:
    return _act(run_id, RunAction.STOP, session, admin)
