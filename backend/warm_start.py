"""Warm starts: a new run begins where a cached pre-training ends, so its teacher's first pair
comes within seconds of creating it, not after minutes of reward-free exploration.

Pre-training is reward-free, so it is cached per (task, seed, settings) and shared by every run
and method that pre-trains on state entropy (``compose.pretrain_cache_path``). Three things keep
caches ready for the runs teachers create:

- a run created without a fixed seed takes a seed whose pre-training is ready
  (:func:`choose_seed`, called when the service creates a run);
- an idle worker pre-trains the next seeds of each task in use, ahead of time
  (:func:`seeds_to_warm`; ``PREWARM_SEEDS``), and gives way to any queued run;
- ``ailp pretrain --task T --seeds 0-4`` warms caches on purpose (a deployment, a demo).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path

from backend.compose import check_config, pretrain_cache_path
from backend.learner.algorithms import shares_pretraining
from backend.learner.checkpoint import CHECKPOINT_NAME
from backend.learner.config import ConfigError, RunConfig
from backend.learner.trainer import Progress

SEED_HORIZON = 64
"""Seeds looked at when choosing one for a new run (a cache beyond it is not searched for)."""


def cache_ready(cfg: RunConfig) -> bool:
    return pretrain_cache_path(cfg).is_file()


def choose_seed(cfg: RunConfig, taken: Iterable[int], horizon: int = SEED_HORIZON) -> int:
    """The seed for a new run that did not fix one: the lowest ready seed no run of the task
    has taken; else the lowest ready one (a shared start beats a wait of minutes); else the
    lowest seed not taken (the next one idle workers warm)."""
    used = set(taken)
    free = next(s for s in range(len(used) + 1) if s not in used)
    if not shares_pretraining(cfg):
        return free
    ready = [s for s in range(horizon) if cache_ready(replace(cfg, seed=s))]
    fresh = [s for s in ready if s not in used]
    return fresh[0] if fresh else ready[0] if ready else free


def seeds_to_warm(cfg: RunConfig, taken: Iterable[int], ahead: int) -> list[int]:
    """Of the next ``ahead`` seeds that new runs would take (the lowest not taken), those whose
    pre-training is not ready yet."""
    if ahead <= 0 or not shares_pretraining(cfg):
        return []
    used = set(taken)
    nxt = [s for s in range(len(used) + ahead) if s not in used][:ahead]
    return [s for s in nxt if not cache_ready(replace(cfg, seed=s))]


def parse_seeds(text: str) -> list[int]:
    """``0-4``, ``0,2,7`` or ``3`` (and mixes: ``0-2,9``), as sorted unique seeds."""
    seeds: set[int] = set()
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise ConfigError(f"--seeds: {text!r} is not a list of seeds such as 0-4 or 0,2,7") from None
        if a < 0 or b < a:
            raise ConfigError(f"--seeds: {part.strip()!r} is not a range of seeds >= 0")
        if b - a >= 10_000:
            raise ConfigError(f"--seeds: {part.strip()!r} holds more than 10,000 seeds")
        seeds.update(range(a, b + 1))
    return sorted(seeds)


def partial_dir(cfg: RunConfig) -> Path:
    """Where a pre-training that gave way keeps its checkpoint, to go on from there next time."""
    cache = pretrain_cache_path(cfg)
    return cache.with_name(f"{cache.stem}.partial")


def warm(
    cfg: RunConfig,
    keep_going: Callable[[], bool] | None = None,
    on_progress: Callable[[Progress], None] | None = None,
) -> Path | None:
    """Pre-train ``cfg`` into its cache unless it is there. Returns the cache file, or None
    where the method shares no pre-training or ``keep_going`` said stop. A pre-training that
    stops short is checkpointed (at an episode end) and the next warm of the same settings goes
    on from there, so an idle worker that gives way to runs again and again still finishes."""
    from backend.compose import build_trainer, resume_trainer

    cfg = check_config(cfg)
    if not shares_pretraining(cfg):
        return None
    if cache_ready(cfg):
        return pretrain_cache_path(cfg)
    folder = partial_dir(cfg)
    trainer = None
    if (folder / CHECKPOINT_NAME).is_file():
        try:
            trainer = resume_trainer(folder, config=cfg)
        except (ConfigError, OSError, KeyError, RuntimeError):  # an older or broken one: start afresh
            trainer = None
    if trainer is None:
        shutil.rmtree(folder, ignore_errors=True)
        trainer = build_trainer(cfg, folder)

    def progress(p: Progress) -> bool:
        if on_progress is not None:
            on_progress(p)
        return keep_going is None or keep_going()

    try:
        trainer.pretrain(progress)
    finally:
        trainer.close()
    if not cache_ready(cfg):
        return None
    shutil.rmtree(folder, ignore_errors=True)
    return pretrain_cache_path(cfg)
