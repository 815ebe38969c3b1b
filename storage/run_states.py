"""The one owner of a run's status: every move a run can make, and who may ask for it.

Routers and workers only name what happened (a teacher's admin asked to pause; the worker's
learner spent its budget); this module decides the new status, writes it with a
compare-and-set (so a request racing a worker's release never overwrites it) and does what
each move implies (the end time, expiring the pairs of an ended run, the event).

::

    queued --claim--> running --pause--> pausing --worker interrupted--> paused --resume--> queued
      |                 |  \\--stop--> stopping --worker interrupted--> stopped
      |                 |--worker finished--> completed    (also from pausing, stopping)
      |                 |--worker failed--> failed          (also from pausing, stopping)
      |                 `--worker shut down--> queued       (the run goes to another worker)
      `--pause--> paused,  --stop--> stopped
"""

from __future__ import annotations

import enum
from typing import Any

from sqlalchemy import update
from sqlalchemy.orm import Session

from storage.events import add_event
from storage.feedback import unused_feedback
from storage.models import TERMINAL_STATUSES, Run, RunStatus, utcnow
from storage.queue import LEASING_STATUSES, expire_open_queries, release_leases


class RunAction(enum.StrEnum):
    """What an admin may ask of a run (the API's POST /runs/{id}/<action>)."""

    PAUSE = "pause"
    """Checkpoint and release the run; a queued run is paused at once."""
    RESUME = "resume"
    """Queue a paused run again, or cancel a pause the worker has not carried out yet."""
    STOP = "stop"
    """End the run for good; it keeps its checkpoint and data."""


class WorkerOutcome(enum.StrEnum):
    """How the worker holding a run let it go."""

    FINISHED = "finished"
    """The learning budget is spent."""
    INTERRUPTED = "interrupted"
    """It checkpointed on request (pause/stop) or because the worker is shutting down."""
    FAILED = "failed"
    """The run cannot go on (a bad configuration, a bug)."""


S = RunStatus
ACTIVE_STATUSES = (S.RUNNING, S.PAUSING, S.STOPPING)
"""Held by a worker (heartbeats keep it)."""

ACTION_MOVES: dict[RunAction, dict[RunStatus, RunStatus]] = {
    RunAction.PAUSE: {S.QUEUED: S.PAUSED, S.RUNNING: S.PAUSING, S.PAUSING: S.PAUSING, S.PAUSED: S.PAUSED},
    RunAction.RESUME: {S.PAUSED: S.QUEUED, S.PAUSING: S.RUNNING, S.QUEUED: S.QUEUED, S.RUNNING: S.RUNNING},
    RunAction.STOP: {S.QUEUED: S.STOPPED, S.PAUSED: S.STOPPED, S.RUNNING: S.STOPPING, S.PAUSING: S.STOPPING,
                     S.STOPPING: S.STOPPING},
}  # fmt: skip
"""status -> new status, per action; a status missing from an action's table refuses it."""

OUTCOME_MOVES: dict[WorkerOutcome, dict[RunStatus, RunStatus]] = {
    WorkerOutcome.FINISHED: {S.RUNNING: S.COMPLETED, S.PAUSING: S.COMPLETED, S.STOPPING: S.COMPLETED},
    WorkerOutcome.INTERRUPTED: {S.RUNNING: S.QUEUED, S.PAUSING: S.PAUSED, S.STOPPING: S.STOPPED},
    WorkerOutcome.FAILED: {S.RUNNING: S.FAILED, S.PAUSING: S.FAILED, S.STOPPING: S.FAILED},
}

ABANDONED: dict[RunStatus, RunStatus] = {S.RUNNING: S.RUNNING, S.PAUSING: S.PAUSED, S.STOPPING: S.STOPPED}
"""A held run whose worker went silent: a running one is claimed again (and resumes from its
checkpoint); a pause or stop it was carrying out takes effect at its last checkpoint."""


class TransitionRefused(Exception):
    """The run's status does not allow this; the message says why (HTTP 409)."""


class FeedbackArrived(Exception):
    """A learner that spent its budget cannot complete yet: feedback its final state does not
    hold arrived after its last look. It takes that feedback, checkpoints, and asks again."""


def allowed_actions(status: RunStatus) -> list[RunAction]:
    """The actions that change something in ``status`` (what the UI offers as buttons)."""
    return [a for a, moves in ACTION_MOVES.items() if status in moves and moves[status] is not status]


def _move(session: Session, run: Run, new: RunStatus, extra: dict[str, Any] | None = None,
          epoch: int | None = None) -> bool:  # fmt: skip
    """Compare-and-set ``run`` from the status it was read in to ``new``."""
    values: dict[str, Any] = {**(extra or {}), "status": new}
    if new in TERMINAL_STATUSES:
        values["finished_at"] = utcnow()
    if new not in ACTIVE_STATUSES:
        values["worker_id"] = None
    cond = [Run.id == run.id, Run.status == run.status]
    if epoch is not None:
        cond.append(Run.epoch == epoch)
    res = session.execute(update(Run).where(*cond).values(**values).execution_options(synchronize_session=False))
    if res.rowcount != 1:  # type: ignore[attr-defined]
        return False
    old = run.status
    session.refresh(run)
    if new is not old:
        if new in TERMINAL_STATUSES:
            expire_open_queries(session, run.id)
        elif new not in LEASING_STATUSES:
            release_leases(session, None, [run.id])  # a halted run's pairs wait in the queue
        add_event(session, run.id, "status", {"status": new.value, "was": old.value, "error": values.get("error")})
    return True


def request(session: Session, run: Run, action: RunAction) -> RunStatus:
    """An admin's action; returns the run's new status or raises :class:`TransitionRefused`."""
    for _ in range(5):
        new = ACTION_MOVES[action].get(run.status)
        if new is None:
            raise TransitionRefused(f"run {run.id} is {run.status.value}; cannot {action.value} it")
        if new is run.status or _move(session, run, new):
            add_event(session, run.id, "control", {"request": action.value})
            return new
        session.refresh(run)  # a worker moved it meanwhile: decide again on what it is now
    raise TransitionRefused(f"run {run.id} keeps changing; try again")


def release(
    session: Session,
    run_id: int,
    epoch: int,
    outcome: WorkerOutcome,
    error: str | None = None,
    progress: dict[str, Any] | None = None,
    holds_feedback: bool = False,
) -> RunStatus | None:
    """The worker holding ``run_id`` at ``epoch`` lets it go; returns the new status, or None if
    the worker no longer held it (another took it over).

    ``holds_feedback``: the learner uses labels and demonstrations, so it may complete only
    once its final state holds all of them; otherwise :class:`FeedbackArrived` is raised and
    the caller's transaction must roll back.
    """
    for _ in range(5):
        run = session.get(Run, run_id, populate_existing=True)
        if run is None or run.epoch != epoch or run.status not in ACTIVE_STATUSES:
            return None
        new = OUTCOME_MOVES[outcome][run.status]
        # The compare-and-set takes the row lock first, so the count below sees every feedback
        # write that got in before it, and none can get in after it (see lock_open_run).
        if _move(session, run, new, {**(progress or {}), "error": error}, epoch=epoch):
            if holds_feedback and outcome is WorkerOutcome.FINISHED and unused_feedback(session, run_id):
                raise FeedbackArrived(f"run {run_id} got feedback after its learner's last look")
            return new
    return None


def reap_abandoned(session: Session, run: Run) -> RunStatus | None:
    """A held run whose worker went silent; returns the status it is now in, or None if it
    changed meanwhile."""
    new = ABANDONED.get(run.status)
    if new is None or new is run.status:
        return new
    return new if _move(session, run, new, epoch=run.epoch) else None
