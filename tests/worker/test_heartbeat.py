"""A live worker keeps its run however slow its episodes are; only a silent one loses it."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from sqlalchemy import select

from backend.learner.config import FeedbackConfig, PretrainConfig, to_dict
from backend.settings import Settings
from backend.worker.worker import Worker
from storage.db import transaction
from storage.models import CheckpointRecord, EventRecord, QueryRecord, Role, Run, RunStatus
from tests import factories as f
from tests.conftest import tiny_config
from tests.processes import wait_until
from tests.worker import slow_env


def test_a_worker_with_episodes_longer_than_the_stale_timeout_keeps_its_run(
    db: Any, database_url: str, tmp_path: Path
) -> None:
    slow_env.register()
    _, factory = db
    # Ten heartbeats per stale timeout: a loaded machine can delay a few, not ten.
    stale = 2.0
    episode_seconds = slow_env.STEP_SECONDS * slow_env.EPISODE_STEPS
    assert episode_seconds > stale  # the premise of the test
    cfg = replace(
        tiny_config(tmp_path, task=slow_env.SLOW_TASK, demos=0, steps=10_000, checkpoint_interval=10_000),
        pretrain=PretrainConfig(random_steps=24, entropy_steps=10_000),
        feedback=FeedbackConfig(prefs_per_round=0, query_interval=10_000, pool_size=6),
    )
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.config = to_dict(cfg)
        rid = r.id
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        heartbeat_seconds=0.2, stale_after_seconds=stale, poll_seconds=0.1,
                        checkpoint_seconds=2.0, worker_threads=1)  # fmt: skip
    first, second = Worker(settings, "first"), Worker(settings, "second")
    threads = [threading.Thread(target=first.run_forever, kwargs={"render": False})]
    threads[0].start()

    def run() -> Run:
        with factory() as s:
            row = s.get(Run, rid)
            assert row is not None
            return row

    try:
        wait_until(lambda: run().status is RunStatus.RUNNING and run().worker_id == "first", 60, "the first claim")
        threads.append(threading.Thread(target=second.run_forever, kwargs={"render": False}))
        threads[1].start()  # polls every 0.1 s for a claimable run
        t_end = time.monotonic() + 3.5 * episode_seconds
        while time.monotonic() < t_end:
            row = run()
            assert row.worker_id == "first" and row.epoch == 1, f"taken over: {row.worker_id} at epoch {row.epoch}"
            time.sleep(0.05)
        assert run().env_steps >= 2 * slow_env.EPISODE_STEPS  # it kept training meanwhile
        # Time-based checkpoints during pre-training (the step-based interval is far away).
        with factory() as s:
            saved = s.scalars(select(CheckpointRecord.env_steps).where(CheckpointRecord.run_id == rid)).all()
        assert saved and run().phase == "pretrain" and max(saved) < cfg.checkpoint_interval
    finally:
        first.stop_event.set()
        second.stop_event.set()
        for t in threads:
            t.join(60)
    with factory() as s:
        claims = s.scalars(select(EventRecord).where(EventRecord.run_id == rid, EventRecord.kind == "status")).all()
    assert [e.payload.get("worker") for e in claims if e.payload.get("status") == "running"] == ["first"]


def test_training_gives_the_renderer_its_time_while_pairs_wait_for_clips(db: Any, tmp_path: Path) -> None:
    from types import SimpleNamespace

    from backend.learner.trainer import Progress
    from backend.worker.heartbeat import Heartbeat
    from storage.artifacts import ArtifactStore
    from storage.runs import claim_run

    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        q = f.query(s, artifacts, r, 0)
        q.ready = False  # its clips are being rendered
        qid = r.id, q.id
    with transaction(factory) as s:
        claim = claim_run(s, "w", 60)
    assert claim is not None and claim.run_id == qid[0]
    progress = Progress(env_steps=1, learning_steps=0, steps_per_second=1.0, last_success=None, labels=0, pending=1,
                        phase="pretrain")  # fmt: skip
    trainer: Any = SimpleNamespace(progress=lambda: progress, yield_share=0.0, interrupt_requested=False,
                                   checkpoint_requested=False)  # fmt: skip
    beats = Heartbeat(factory, claim, 60, 3600, lambda: False, render_yield_share=0.5)
    beats.trainer = trainer
    beats.beat()
    assert trainer.yield_share == 0.5
    with transaction(factory) as s:
        row = s.get(QueryRecord, qid[1])
        assert row is not None
        row.ready = True
    beats.beat()
    assert trainer.yield_share == 0.0  # the clips are ready: training takes its time back
    none = Heartbeat(factory, claim, 60, 3600, lambda: False, render_yield_share=0.0)
    none.trainer = trainer
    with transaction(factory) as s:
        f.query(s, artifacts, s.get(Run, qid[0]), 1).ready = False  # type: ignore[arg-type]
    none.beat()
    assert trainer.yield_share == 0.0  # RENDER_YIELD_SHARE=0: never


def test_with_auto_threads_the_trainer_takes_one_thread_beside_busy_processes(db: Any, tmp_path: Path) -> None:
    import subprocess
    import sys
    from types import SimpleNamespace

    from backend.learner.trainer import Progress
    from backend.worker.heartbeat import Heartbeat
    from storage.runs import claim_run

    _, factory = db
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        f.run(s, admin)
    with transaction(factory) as s:
        claim = claim_run(s, "w", 60)
    assert claim is not None
    progress = Progress(env_steps=1, learning_steps=0, steps_per_second=1.0, last_success=None, labels=0, pending=0,
                        phase="pretrain")  # fmt: skip
    trainer: Any = SimpleNamespace(progress=lambda: progress, yield_share=0.0, interrupt_requested=False,
                                   checkpoint_requested=False, threads_wanted=2)  # fmt: skip
    beats = Heartbeat(factory, claim, 60, 3600, lambda: False, auto_threads=True)
    beats.trainer = trainer
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        time.sleep(1.5)
        beats.beat()
    finally:
        for b in burners:
            b.kill()
            b.wait()
    assert trainer.threads_wanted == 1
    fixed = Heartbeat(factory, claim, 60, 3600, lambda: False)  # WORKER_THREADS set: never changed
    fixed.trainer = trainer
    trainer.threads_wanted = None
    fixed.beat()
    assert trainer.threads_wanted is None
