"""Run ownership by training workers: atomic claims, fenced heartbeats, releases.

A claim increments the run's ``epoch``; every later write by the worker is conditional on that
epoch, so a worker that lost its run (it stalled, another took over) finds out at its next
heartbeat and lets go, rather than two workers training one run.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy import and_, or_, select, update
from sqlalchemy.orm import Session

from storage.events import add_event
from storage.models import Run, RunControl, RunStatus, utcnow
from storage.queue import expire_open_queries


@dataclass(frozen=True)
class Claim:
    run_id: int
    epoch: int
    config: dict[str, Any]
    resumed_from: RunStatus


def claim_run(session: Session, worker_id: str, stale_after_seconds: float) -> Claim | None:
    """Take the oldest queued run, or a running one whose worker stopped reporting (or that
    this very worker held before it was restarted)."""
    now = utcnow()
    stale = now - timedelta(seconds=stale_after_seconds)
    claimable = or_(
        Run.status == RunStatus.QUEUED,
        and_(Run.status == RunStatus.RUNNING, or_(Run.heartbeat_at < stale, Run.worker_id == worker_id)),
    )
    for _ in range(5):
        run = session.scalars(
            select(Run).where(claimable).order_by(Run.id).limit(1).with_for_update(skip_locked=True)
        ).first()
        if run is None:
            return None
        previous, epoch = run.status, run.epoch
        res = session.execute(
            update(Run)
            .where(Run.id == run.id, Run.epoch == epoch, Run.status == previous)
            .values(status=RunStatus.RUNNING, worker_id=worker_id, epoch=epoch + 1, heartbeat_at=now, error=None)
            .execution_options(synchronize_session=False)
        )
        if res.rowcount == 1:  # type: ignore[attr-defined]
            add_event(session, run.id, "status", {"status": RunStatus.RUNNING.value, "worker": worker_id})
            return Claim(run.id, epoch + 1, dict(run.config), previous)
    return None


class LostClaim(Exception):
    """Another worker owns the run now."""


def heartbeat(session: Session, run_id: int, epoch: int, progress: dict[str, Any]) -> RunControl | None:
    """Report progress; returns what the API asked for (pause/stop), raises LostClaim."""
    res = session.execute(
        update(Run)
        .where(Run.id == run_id, Run.epoch == epoch, Run.status == RunStatus.RUNNING)
        .values(heartbeat_at=utcnow(), **progress)
        .execution_options(synchronize_session=False)
    )
    if res.rowcount != 1:  # type: ignore[attr-defined]
        raise LostClaim(f"run {run_id} is no longer held at epoch {epoch}")
    return session.scalar(select(Run.control).where(Run.id == run_id))


def release(
    session: Session,
    run_id: int,
    epoch: int,
    status: RunStatus,
    error: str | None = None,
    progress: dict[str, Any] | None = None,
) -> bool:
    """Hand the run back in ``status``, with the learner's final ``progress`` columns."""
    values: dict[str, Any] = {**(progress or {}), "status": status, "worker_id": None, "control": None, "error": error}
    if status in (RunStatus.COMPLETED, RunStatus.STOPPED, RunStatus.FAILED):
        values["finished_at"] = utcnow()
    res = session.execute(
        update(Run)
        .where(Run.id == run_id, Run.epoch == epoch)
        .values(**values)
        .execution_options(synchronize_session=False)
    )
    if res.rowcount != 1:  # type: ignore[attr-defined]
        return False
    if status in (RunStatus.COMPLETED, RunStatus.STOPPED, RunStatus.FAILED):
        expire_open_queries(session, run_id)
    add_event(session, run_id, "status", {"status": status.value, "error": error})
    return True
