"""Where a run stands: steps of its phase done of planned, and the time left at its recent speed."""

from __future__ import annotations

from datetime import timedelta

from backend.learner.config import PretrainConfig, RunConfig, to_dict
from backend.service.run_progress import PhaseProgress, run_config_of
from backend.service.run_progress import phase_progress as _phase_progress
from storage.models import Run, RunStatus, utcnow


def phase_progress(run: Run) -> PhaseProgress:
    return _phase_progress(run, run_config_of(run))


def _run(**kw: object) -> Run:
    cfg = RunConfig(task="button-press", steps=40_000, pretrain=PretrainConfig(random_steps=1000, entropy_steps=9000))
    values = {"status": RunStatus.RUNNING, "phase": "pretrain", "env_steps": 1250, "learning_steps": 0,
              "steps_per_second": 5.0, "heartbeat_at": utcnow(), "config": to_dict(cfg)} | kw  # fmt: skip
    return Run(name="r", task="button-press", method="ailp", owner_id=1, **values)


def test_pretraining_shows_its_own_steps_and_the_time_to_the_first_pairs() -> None:
    p = phase_progress(_run())
    assert (p.phase, p.done, p.planned) == ("pre-training", 1250, 10_000)
    assert p.seconds_left == (10_000 - 1250) / 5.0  # 29 min 10 s at 5 steps/s


def test_learning_counts_learning_steps() -> None:
    p = phase_progress(_run(phase="learning", env_steps=12_000, learning_steps=2_000, steps_per_second=20.0))
    assert (p.phase, p.done, p.planned, p.seconds_left) == ("learning", 2_000, 40_000, 1_900.0)


def test_no_estimate_without_a_live_worker() -> None:
    assert phase_progress(_run(status=RunStatus.PAUSED)).seconds_left is None
    assert phase_progress(_run(steps_per_second=0.0)).seconds_left is None
    stale = utcnow() - timedelta(minutes=5)
    assert phase_progress(_run(heartbeat_at=stale)).seconds_left is None
    queued = phase_progress(_run(status=RunStatus.QUEUED, phase="queued", env_steps=0, heartbeat_at=None))
    assert (queued.phase, queued.done, queued.seconds_left) == ("pre-training", 0, None)
    broken = phase_progress(_run(config={"task": "button-press", "steps": 7, "sac": {"nope": 1}}))
    assert (broken.planned, broken.seconds_left) == (7, None)  # unloadable settings: no estimate, no error
