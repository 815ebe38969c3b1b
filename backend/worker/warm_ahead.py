"""What an idle worker does: pre-train the seeds that the next runs of each task in use would
take (``backend.warm_start``), so that a teacher's new run starts where a cache ends. It gives
way at the next episode end to any queued run, and to a shutdown, keeping what it has done: the
next idle spell goes on from there (``warm_start.warm``), so giving way often still finishes."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.compose import check_config, pretrain_cache_path
from backend.learner.algorithms import shares_pretraining
from backend.learner.config import RunConfig
from backend.settings import Settings
from backend.warm_start import seeds_to_warm, warm
from storage.models import Run
from storage.runs import queued_run_waiting, seeds_in_use

log = logging.getLogger("ailp.worker")

RECENT_RUNS = 20
"""The runs whose settings are warmed ahead: the latest ones (a task out of use is dropped)."""


class WarmAhead:
    def __init__(
        self,
        factory: sessionmaker[Session],
        settings: Settings,
        as_on_worker: Callable[[dict], RunConfig],
        should_stop: Callable[[], bool],
    ) -> None:
        self.factory = factory
        self.ahead = settings.prewarm_seeds
        self.as_on_worker = as_on_worker
        self.should_stop = should_stop
        self.failed: set[str] = set()
        """Settings whose warm-up raised once: not retried by this process."""

    def next_target(self) -> RunConfig | None:
        """The first seed not ready among those the next runs of a recent run's task and
        settings would take; None when every one is ready."""
        if self.ahead <= 0:
            return None
        with self.factory() as s:
            configs = s.scalars(select(Run.config).order_by(Run.id.desc()).limit(RECENT_RUNS)).all()
            seen: set[str] = set()
            for raw in configs:
                try:
                    cfg = check_config(self.as_on_worker(dict(raw)))
                except Exception:  # a run whose settings no longer load: its own worker says why
                    continue
                if not shares_pretraining(cfg):
                    continue
                key = str(pretrain_cache_path(replace(cfg, seed=0)))
                if key in seen or key in self.failed:
                    continue
                seen.add(key)
                todo = seeds_to_warm(cfg, seeds_in_use(s, cfg.task), self.ahead)
                if todo:
                    return replace(cfg, seed=todo[0])
        return None

    def step(self) -> bool:
        """Warm one seed. Returns False when there was nothing to warm."""
        cfg = self.next_target()
        if cfg is None:
            return False

        def keep_going() -> bool:
            if self.should_stop():
                return False
            with self.factory() as s:
                return not queued_run_waiting(s)

        if not keep_going():
            return True
        log.info("idle: pre-training %s seed %s ahead of new runs", cfg.task, cfg.seed)
        try:
            done = warm(cfg, keep_going)
        except Exception:
            log.exception("pre-training %s seed %s ahead failed; not trying these settings again", cfg.task, cfg.seed)
            self.failed.add(str(pretrain_cache_path(replace(cfg, seed=0))))
            return True
        log.info("idle: %s seed %s %s", cfg.task, cfg.seed,
                 "ready" if done else "gave way to a queued run (kept; it goes on from there next time)")  # fmt: skip
        return True
