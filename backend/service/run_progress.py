"""Where a run stands: its phase's steps done of steps planned, and the time left, from the
worker's recent speed (``Trainer.steps_per_second``), so that every page can show a wait; and
whether a demonstration given to it now would ever be read (uploads, tele-operation, the UI)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from backend.learner.algorithms import demonstration_refusal, method_info, pretrain_length
from backend.learner.config import Method, RunConfig, from_dict
from storage.models import TERMINAL_STATUSES, Run, RunStatus, utcnow

STALE_SPEED_SECONDS = 30.0
"""A speed reported longer ago than this is no basis for an estimate (the worker is gone)."""


@dataclass(frozen=True)
class PhaseProgress:
    phase: str
    """pre-training or learning (or the run's status when neither runs)."""
    done: int
    """Environment steps of pre-training, or learning steps, done."""
    planned: int
    seconds_left: float | None
    """Until the phase ends; None when nothing runs or the speed is unknown or stale."""


def run_config_of(run: Run) -> RunConfig | None:
    """The run's settings, parsed once per response; None where they no longer load (the run
    then shows no estimate and no 500)."""
    try:
        return from_dict(RunConfig, dict(run.config))
    except Exception:
        return None


def feedback_flag(run: Run, name: str) -> bool:
    """A boolean ``feedback.*`` setting of the run (``show_prediction``, ``study_mode``; both
    default to false), read from its stored settings without parsing them all: request handlers
    ask it per query."""
    feedback = run.config.get("feedback") if isinstance(run.config, dict) else None
    return bool(isinstance(feedback, dict) and feedback.get(name))


def phase_progress(run: Run, cfg: RunConfig | None, now: datetime | None = None) -> PhaseProgress:
    if cfg is None:
        return PhaseProgress(run.phase, run.learning_steps, int(run.config.get("steps", 1)), None)
    pre = pretrain_length(cfg)
    pretraining = run.phase in ("queued", "random", "pretrain") and run.learning_steps == 0
    if pretraining and pre > 0:
        phase, done, planned = "pre-training", min(run.env_steps, pre), pre
    else:
        phase, done, planned = "learning", min(run.learning_steps, cfg.steps), cfg.steps
    left = None
    fresh = (
        run.heartbeat_at is not None and ((now or utcnow()) - run.heartbeat_at).total_seconds() < STALE_SPEED_SECONDS
    )
    if run.status is RunStatus.RUNNING and fresh and run.steps_per_second > 0:
        left = round(max(planned - done, 0) / run.steps_per_second, 1)
    return PhaseProgress(phase, done, planned, left)


def demonstrations_refused(run: Run) -> str | None:
    """Why the run's method would never read a demonstration given to it now (None: it would):
    what uploads, tele-operation and the dashboard all go by. A worker's first claim starts it."""
    if run.status in TERMINAL_STATUSES:
        return f"run {run.id} is {run.status.value}"
    try:
        info = method_info(Method(run.method))
    except ValueError:
        return f"run {run.id} has an unknown method {run.method!r}"
    reason = demonstration_refusal(info, started=run.epoch > 0)
    return None if reason is None else f"run {run.id}: {reason}"
