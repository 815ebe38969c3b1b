from __future__ import annotations

import threading
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy import update

from storage.db import transaction
from storage.models import Role, Run, RunStatus, utcnow
from storage.run_states import WorkerOutcome, release
from storage.runs import LostClaim, claim_run, heartbeat
from tests import factories as f


def test_one_claim_per_run_under_contention(db: Any) -> None:
    _, factory = db
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run_id = f.run(s, admin).id
    claims: list[Any] = []
    lock = threading.Lock()

    def worker(name: str) -> None:
        with transaction(factory) as s:
            c = claim_run(s, name, stale_after_seconds=60)
        with lock:
            claims.append(c)

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    won = [c for c in claims if c is not None]
    assert len(won) == 1 and won[0].run_id == run_id and won[0].epoch == 1


def test_stale_runs_are_taken_over_and_the_old_worker_fenced(db: Any) -> None:
    _, factory = db
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run_id = f.run(s, admin).id
    with transaction(factory) as s:
        first = claim_run(s, "w1", 60)
    assert first is not None
    with transaction(factory) as s:
        assert claim_run(s, "w2", 60) is None  # fresh heartbeat: nobody else may take it
        # w1 went silent.
        s.execute(update(Run).where(Run.id == run_id).values(heartbeat_at=utcnow() - timedelta(seconds=120)))
    with transaction(factory) as s:
        second = claim_run(s, "w2", 60)
    assert second is not None and second.epoch == first.epoch + 1
    with transaction(factory) as s, pytest.raises(LostClaim):
        heartbeat(s, run_id, first.epoch, {"env_steps": 5})
    with transaction(factory) as s:
        assert release(s, run_id, first.epoch, WorkerOutcome.FINISHED) is None
        assert heartbeat(s, run_id, second.epoch, {"env_steps": 7}) is RunStatus.RUNNING
        assert release(s, run_id, second.epoch, WorkerOutcome.FINISHED) is RunStatus.COMPLETED
    with factory() as s:
        run = s.get(Run, run_id)
        assert run.status is RunStatus.COMPLETED and run.env_steps == 7 and run.finished_at is not None


def test_a_restarted_worker_takes_back_its_own_run_at_once(db: Any) -> None:
    _, factory = db
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        f.run(s, admin)
    with transaction(factory) as s:
        c1 = claim_run(s, "host-worker", 60)
    with transaction(factory) as s:
        c2 = claim_run(s, "host-worker", 60)
    assert c1 is not None and c2 is not None and c2.epoch == c1.epoch + 1
