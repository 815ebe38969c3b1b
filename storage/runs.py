"""Run ownership by training workers: atomic claims and fenced heartbeats (releases, like every
status change, are in ``run_states``).

A claim increments the run's ``epoch``; every later write by the worker is conditional on that
epoch, so a worker that lost its run (it stalled, another took over) finds out at its next
heartbeat and lets go, rather than two workers training one run.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy import and_, or_, select, text, update
from sqlalchemy.orm import Session

from storage.events import add_event
from storage.models import Run, RunStatus, utcnow
from storage.run_states import ACTIVE_STATUSES, reap_abandoned


@dataclass(frozen=True)
class Claim:
    run_id: int
    epoch: int
    config: dict[str, Any]
    resumed_from: RunStatus


def claim_run(session: Session, worker_id: str, stale_after_seconds: float) -> Claim | None:
    """Take the oldest queued run, or a held one whose worker stopped reporting (or that this
    very worker held before it was restarted). A silent worker's pause or stop takes effect
    instead (``run_states.ABANDONED``)."""
    now = utcnow()
    stale = now - timedelta(seconds=stale_after_seconds)
    claimable = or_(
        Run.status == RunStatus.QUEUED,
        and_(Run.status.in_(ACTIVE_STATUSES), or_(Run.heartbeat_at < stale, Run.worker_id == worker_id)),
    )
    for _ in range(10):
        run = session.scalars(
            select(Run).where(claimable).order_by(Run.id).limit(1).with_for_update(skip_locked=True)
        ).first()
        if run is None:
            return None
        if run.status is not RunStatus.QUEUED and reap_abandoned(session, run) is not RunStatus.RUNNING:
            continue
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


def heartbeat(session: Session, run_id: int, epoch: int, progress: dict[str, Any]) -> RunStatus:
    """Report progress; returns the run's status (pausing or stopping: the admin asked for it),
    raises LostClaim."""
    res = session.execute(
        update(Run)
        .where(Run.id == run_id, Run.epoch == epoch, Run.status.in_(ACTIVE_STATUSES))
        .values(heartbeat_at=utcnow(), **progress)
        .execution_options(synchronize_session=False)
    )
    if res.rowcount != 1:  # type: ignore[attr-defined]
        raise LostClaim(f"run {run_id} is no longer held at epoch {epoch}")
    status = session.scalar(select(Run.status).where(Run.id == run_id))
    assert status is not None
    return status


_SEED_CHOICE_LOCK = 0x53454544  # "SEED": the class of PostgreSQL advisory locks, one per task


def seeds_in_use(session: Session, task: str) -> set[int]:
    """The seeds of the task's runs, whatever their status (a new run prefers another)."""
    configs = session.scalars(select(Run.config).where(Run.task == task))
    return {int(c["seed"]) for c in configs if isinstance(c, dict) and isinstance(c.get("seed"), int)}


def seeds_taken_for_new_run(session: Session, task: str) -> set[int]:
    """``seeds_in_use``, read by a transaction that will add a run with a seed chosen from it:
    until it ends, no other such transaction reads them for the same task, so that concurrent
    creations choose distinct seeds. On PostgreSQL under an advisory lock per task (200
    concurrent creations got 38 distinct seeds without it); SQLite's transactions are already
    one at a time (``BEGIN IMMEDIATE``, ``db.py``)."""
    if session.get_bind().dialect.name == "postgresql":
        key = zlib.crc32(task.encode())
        session.execute(
            text("SELECT pg_advisory_xact_lock(:cls, :key)"),
            {"cls": _SEED_CHOICE_LOCK, "key": key - 2**32 if key >= 2**31 else key},
        )
    return seeds_in_use(session, task)


def queued_run_waiting(session: Session) -> bool:
    """A run waits for a worker: what an idle worker's warm-up gives way to."""
    return session.scalar(select(Run.id).where(Run.status == RunStatus.QUEUED).limit(1)) is not None
