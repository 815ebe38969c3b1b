"""An idle worker pre-trains the seeds the next runs of a task in use would take, and gives way
to a queued run at once."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from backend.learner.config import PretrainConfig, to_dict
from backend.settings import Settings, run_config_for_worker
from backend.warm_start import cache_ready, partial_dir
from backend.worker.worker import Worker
from storage.db import transaction
from storage.models import Role, Run, RunStatus
from tests import factories as f
from tests.conftest import tiny_config
from tests.processes import wait_until


def test_an_idle_worker_warms_the_next_seeds_and_gives_way_to_a_queued_run(
    db: Any, database_url: str, tmp_path: Path
) -> None:
    _, factory = db
    quick = replace(tiny_config(tmp_path), pretrain=PretrainConfig(random_steps=40, entropy_steps=40))
    # Far longer than the test waits: a warm-up that is still going when a run arrives.
    # (demos=0: the slow task has no scripted expert, and a config that does not load is skipped)
    slow = replace(quick, task="AilpTestSlowReach-v0", demos=0,
                   pretrain=PretrainConfig(random_steps=40, entropy_steps=50_000))  # fmt: skip
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        heartbeat_seconds=0.2, poll_seconds=0.1, worker_threads=1, prewarm_seeds=2)  # fmt: skip
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        done = f.run(s, admin)
        done.config, done.status = to_dict(quick), RunStatus.COMPLETED
    on_worker = run_config_for_worker(to_dict(quick), settings)
    worker = Worker(settings, "warm")
    thread = threading.Thread(target=worker.run_forever, kwargs={"render": False})
    thread.start()
    try:
        # Seed 0 is taken by the finished run: the next runs would take 1 and 2.
        wait_until(lambda: all(cache_ready(replace(on_worker, seed=s)) for s in (1, 2)), 120, "seeds 1 and 2 warmed")
        assert not cache_ready(replace(on_worker, seed=0)) and not cache_ready(replace(on_worker, seed=3))

        from tests.worker import slow_env

        slow_env.register()
        with transaction(factory) as s:
            other = f.run(s, admin, task=slow.task)
            other.config, other.status = to_dict(slow), RunStatus.COMPLETED
        slow_seed = replace(run_config_for_worker(to_dict(slow), settings), seed=1)
        wait_until(lambda: partial_dir(slow_seed).is_dir(), 60, "the slow task's warm-up to start")
        time.sleep(3 * slow_env.STEP_SECONDS * slow_env.EPISODE_STEPS)  # it is warming the slow task now
        with transaction(factory) as s:
            queued = f.run(s, admin)
            queued.config = to_dict(replace(quick, seed=1, steps=50))
            rid = queued.id
        t0 = time.monotonic()

        def claimed() -> bool:
            with factory() as s:
                row = s.get(Run, rid)
                return row is not None and row.worker_id == "warm"

        wait_until(claimed, 60, "the queued run claimed")
        waited = time.monotonic() - t0
        # At the warm-up's next episode end (2.4 s episodes), not after its 50,000 steps.
        assert waited < 15, waited
        assert not cache_ready(slow_seed)  # gave way, cached nothing yet ...
        wait_until(lambda: (partial_dir(slow_seed) / "checkpoint.pt").is_file(), 30, "the warm-up's checkpoint")
        # ... and kept what it had done, to go on from there when idle again.
    finally:
        worker.stop_event.set()
        thread.join(60)
    assert not thread.is_alive()
