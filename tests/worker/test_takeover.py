"""Real worker processes: a frozen (SIGSTOPped) worker is taken over and its run resumes from
its last checkpoint, pre-training included; a worker exits within seconds of SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from sqlalchemy import select

from backend.learner.config import PretrainConfig, to_dict
from storage.db import transaction
from storage.models import CheckpointRecord, EventRecord, Role, Run, RunStatus
from tests import factories as f
from tests.conftest import tiny_config
from tests.processes import wait_until

STALE = 3.0


def _worker(name: str, env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("ab") as out:
        return subprocess.Popen([sys.executable, "-m", "backend.cli", "worker", "--name", name, "--no-render"],
                                env=env, stdout=out, stderr=subprocess.STDOUT)  # fmt: skip


def _stop(p: subprocess.Popen[bytes]) -> float:
    """SIGTERM; returns the seconds it took to exit."""
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        p.wait(60)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    return time.monotonic() - t0


def test_a_frozen_worker_is_taken_over_mid_pretraining_and_the_run_resumes_from_its_checkpoint(
    db: Any, database_url: str, tmp_path: Path
) -> None:
    _, factory = db
    # Pre-training lasts the whole test; a checkpoint every 200 steps (5 episodes).
    cfg = replace(tiny_config(tmp_path, steps=100_000, checkpoint_interval=200),
                  pretrain=PretrainConfig(random_steps=80, entropy_steps=1_000_000))  # fmt: skip
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.config = to_dict(cfg)
        rid = r.id
    env = {**os.environ, "DATABASE_URL": database_url, "ARTIFACT_DIR": str(tmp_path / "art"),
           "DATA_DIR": str(tmp_path / "data"), "HEARTBEAT_SECONDS": "0.3", "STALE_AFTER_SECONDS": str(STALE),
           "POLL_SECONDS": "0.2", "WORKER_THREADS": "1", "TRAIN_NICENESS": "0"}  # fmt: skip

    def run() -> Run:
        with factory() as s:
            row = s.get(Run, rid)
            assert row is not None
            return row

    def checkpoints(worker: str) -> list[int]:
        with factory() as s:
            q = select(CheckpointRecord.env_steps).where(CheckpointRecord.run_id == rid,
                                                         CheckpointRecord.worker_id == worker)  # fmt: skip
            return sorted(s.scalars(q))

    a = _worker("a", env, tmp_path / "a.log")
    b: subprocess.Popen[bytes] | None = None
    try:
        wait_until(lambda: len(checkpoints("a")) >= 2, 120, "two checkpoints by worker a")
        os.kill(a.pid, signal.SIGSTOP)
        time.sleep(0.5)  # a checkpoint being written when the signal came lands or not; either is fine
        held = checkpoints("a")[-1]
        assert run().phase == "pretrain" and held > 0
        b = _worker("b", env, tmp_path / "b.log")
        wait_until(lambda: run().worker_id == "b", 30 + STALE, "worker b taking over")
        assert run().epoch == 2
        with factory() as s:
            claimed = s.scalars(select(EventRecord.id).where(EventRecord.run_id == rid, EventRecord.kind == "status")
                                .order_by(EventRecord.id.desc()).limit(1)).one()  # fmt: skip

        def first_progress_by_b() -> Any:
            with factory() as s:
                return s.scalars(select(EventRecord).where(EventRecord.run_id == rid, EventRecord.id > claimed,
                                                           EventRecord.kind == "progress")
                                 .order_by(EventRecord.id).limit(1)).first()  # fmt: skip

        resumed = wait_until(first_progress_by_b, 60, "worker b's first progress").payload
        # Resumed from a's last checkpoint (not from env step 0), still pre-training.
        assert resumed["env_steps"] >= held and resumed["phase"] == "pretrain", (resumed, held)
        wait_until(lambda: checkpoints("b"), 60, "a checkpoint by worker b")
        assert min(checkpoints("b")) > held

        # Thawed, worker a finds its claim gone and lets the run go without writing anything.
        a_checkpoints = checkpoints("a")
        os.kill(a.pid, signal.SIGCONT)
        wait_until(lambda: "letting it go" in (tmp_path / "a.log").read_text(), 30, "worker a letting go")
        assert checkpoints("a") == a_checkpoints and run().worker_id == "b" and a.poll() is None

        assert _stop(a) < 10
        assert _stop(b) < 10
        b = None
        row = run()
        assert row.status is RunStatus.QUEUED and row.worker_id is None  # handed back, not ended
        assert row.env_steps == checkpoints("b")[-1]  # after a checkpoint of where it was
    finally:
        for p in (a, b):
            if p is not None and p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
                p.kill()
                p.wait()
