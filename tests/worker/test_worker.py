"""A worker in-process: it trains a queued run, honours pause, resume and stop, and hands its
run back to the queue when it is shut down."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from sqlalchemy import select

from backend.learner.config import to_dict
from backend.settings import Settings
from backend.worker.worker import Worker
from storage.db import transaction
from storage.models import CheckpointRecord, Role, Run, RunStatus
from storage.run_states import RunAction, request
from tests import factories as f
from tests.conftest import tiny_config
from tests.factories import FIRST
from tests.processes import wait_until


def test_pause_resume_stop_and_shutdown(db: Any, database_url: str, tmp_path: Path) -> None:
    _, factory = db
    cfg = to_dict(tiny_config(tmp_path, steps=100_000, checkpoint_interval=100_000))
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.config = cfg
        rid = r.id
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        heartbeat_seconds=0.1, poll_seconds=0.1, worker_threads=1)  # fmt: skip
    worker = Worker(settings, "w")
    thread = threading.Thread(target=worker.run_forever, kwargs={"render": False})
    thread.start()

    def run() -> Run:
        with factory() as s:
            row = s.get(Run, rid)
            assert row is not None
            return row

    def act(action: RunAction) -> RunStatus:  # what POST /runs/{id}/<action> does
        with transaction(factory) as s:
            row = s.get(Run, rid)
            assert row is not None
            return request(s, row, action)

    try:
        wait_until(lambda: run().env_steps > 0, 120)
        assert act(RunAction.PAUSE) is RunStatus.PAUSING
        wait_until(lambda: run().status is RunStatus.PAUSED, 120)
        paused_at = run().env_steps
        with factory() as s:
            ck = s.scalars(select(CheckpointRecord).where(CheckpointRecord.run_id == rid)).all()
        assert ck and ck[-1].env_steps == paused_at
        time.sleep(0.5)
        assert run().env_steps == paused_at  # nothing trains a paused run
        assert act(RunAction.RESUME) is RunStatus.QUEUED
        wait_until(lambda: run().status is RunStatus.RUNNING and run().env_steps > paused_at, 120)
        assert run().epoch == 2
        worker.stop_event.set()  # the worker shuts down: the run goes back to the queue
        thread.join(60)
        assert run().status is RunStatus.QUEUED
        worker2 = Worker(settings, "w2")
        thread = threading.Thread(target=worker2.run_forever, kwargs={"render": False})
        thread.start()
        wait_until(lambda: run().status is RunStatus.RUNNING and run().worker_id == "w2", 120)
        assert act(RunAction.STOP) is RunStatus.STOPPING
        wait_until(lambda: run().status is RunStatus.STOPPED, 120)
        assert run().finished_at is not None
        worker2.stop_event.set()
    finally:
        worker.stop_event.set()
        thread.join(60)


def test_a_bad_config_fails_the_run_with_a_message(db: Any, database_url: str, tmp_path: Path) -> None:
    _, factory = db
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.config = {"task": "point-reach", "sac": {"batch_size": -3}}
        rid = r.id
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data")
    Worker(settings, "w").run_forever(render=False, once=True)
    with factory() as s:
        row = s.get(Run, rid)
        assert row is not None and row.status is RunStatus.FAILED and "sac.batch_size" in (row.error or "")


def test_a_demonstration_the_learner_cannot_use_is_quarantined_and_the_run_completes(
    db: Any, database_url: str, tmp_path: Path
) -> None:
    import numpy as np

    from backend.learner.trajectory import save_trajectories
    from storage.artifacts import ArtifactStore
    from storage.models import DemonstrationRecord, EventRecord

    _, factory = db
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        heartbeat_seconds=0.2, worker_threads=1)  # fmt: skip
    artifacts = ArtifactStore(settings.artifact_dir)
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.config = to_dict(tiny_config(tmp_path, steps=300))
        rid = r.id
        # Files that got past the upload checks (an older version, a disk fault): NaN in obs,
        # and one that is not there at all.
        bad = f.point_reach_trajectory(0)
        bad.obs[3, 1] = np.nan
        for i, traj in enumerate((bad, None)):
            rec = DemonstrationRecord(run_id=rid, user_id=admin.id, name=f"bad{i}", length=40, true_return=0.0,
                                      success=False, array_path=f"runs/{rid}/demos/bad{i}.npz")  # fmt: skip
            s.add(rec)
            if traj is not None:
                save_trajectories(artifacts.path(rec.array_path), [traj], {"task": "point-reach"})
        good = f.point_reach_trajectory(1)
        rec = DemonstrationRecord(run_id=rid, user_id=admin.id, name="good", length=40, true_return=0.0,
                                  success=False, array_path=f"runs/{rid}/demos/good.npz")  # fmt: skip
        s.add(rec)
        save_trajectories(artifacts.path(rec.array_path), [good], {"task": "point-reach"})
    Worker(settings, "w").run_forever(render=False, once=True)
    with factory() as s:
        run = s.get(Run, rid)
        assert run is not None and run.status is RunStatus.COMPLETED, run.error
        demos = {d.name: d for d in s.scalars(select(DemonstrationRecord).where(DemonstrationRecord.run_id == rid))}
        assert "obs: holds NaN" in (demos["bad0"].rejected_reason or "") and demos["bad0"].used_gen is None
        assert demos["bad1"].rejected_at is not None and str(tmp_path) not in (demos["bad1"].rejected_reason or "")
        assert demos["good"].rejected_at is None and demos["good"].used_gen is not None
        rejected = s.scalars(select(EventRecord).where(EventRecord.kind == "demonstration_rejected")).all()
        assert len(rejected) == 2


def test_a_run_completes_only_with_every_label_in_its_final_checkpoint(
    db: Any, database_url: str, tmp_path: Path
) -> None:
    """Labels the learner has not taken when its budget is spent (here all of them: they stay in
    a long undo window) are taken into a last checkpoint before the run completes."""
    import contextlib

    import torch
    from sqlalchemy import func, update

    from storage.models import LabelRecord, QueryRecord, QueryStatus, utcnow
    from storage.queue import QueueConflict, answer

    _, factory = db
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        heartbeat_seconds=0.2, worker_threads=1, undo_window_seconds=3600)  # fmt: skip
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        r = f.run(s, admin)
        r.config = to_dict(tiny_config(tmp_path, steps=360))
        rid, uid = r.id, admin.id
    done = threading.Event()

    def teacher() -> None:  # answers every pair as soon as it is asked
        while not done.is_set():
            with transaction(factory) as s:  # the lease, as GET /queries/next: its own transaction
                ids = s.scalars(select(QueryRecord.id).where(QueryRecord.status == QueryStatus.PENDING)).all()
                s.execute(update(QueryRecord).where(QueryRecord.id.in_(ids))
                          .values(status=QueryStatus.LEASED, leased_to=uid, lease_expires_at=utcnow()))  # fmt: skip
            for qid in ids:  # then each answer, as POST /queries/{id}/answer
                with contextlib.suppress(QueueConflict), transaction(factory) as s:  # the run ended meanwhile
                    q = s.get(QueryRecord, qid)
                    assert q is not None
                    answer(s, q, uid, FIRST, 1, None)
            time.sleep(0.05)

    thread = threading.Thread(target=teacher)
    thread.start()
    try:
        Worker(settings, "w").run_forever(render=False, once=True)
    finally:
        done.set()
        thread.join(10)
    with factory() as s:
        run = s.get(Run, rid)
        assert run is not None and run.status is RunStatus.COMPLETED, run.error
        labels = s.scalar(select(func.count()).select_from(LabelRecord))
        unused = s.scalar(select(func.count()).where(LabelRecord.used_gen.is_(None)))
    assert labels and labels >= 8 and unused == 0
    state = torch.load(tmp_path / "art" / "runs" / str(rid) / "checkpoint.pt", weights_only=False)
    assert len(state["trainer"]["prefs"]["answers"]) == labels


def test_a_run_started_from_another_run_takes_its_labels_and_demonstrations(
    db: Any, database_url: str, tmp_path: Path
) -> None:
    from backend.learner.checkpoint import load_checkpoint
    from backend.learner.trajectory import save_trajectories
    from storage.artifacts import ArtifactStore
    from storage.models import DemonstrationRecord, LabelRecord

    _, factory = db
    settings = Settings(database_url=database_url, artifact_dir=tmp_path / "art", data_dir=tmp_path / "data",
                        heartbeat_seconds=0.2, worker_threads=1)  # fmt: skip
    artifacts = ArtifactStore(settings.artifact_dir)
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        teacher, _ = f.user(s, Role.TEACHER, "t")
        source = f.run(s, admin)
        source.config = to_dict(tiny_config(tmp_path, steps=300, demos=0))
        for i, response in enumerate((FIRST, f.SECOND, f.CANT_TELL)):
            q = f.query(s, artifacts, source, i)
            s.add(LabelRecord(query_id=q.id, run_id=source.id, user_id=teacher.id, response=response,
                              response_version=1))  # fmt: skip
        demo = DemonstrationRecord(run_id=source.id, user_id=teacher.id, name="take", length=40, true_return=0.0,
                                   success=False, array_path=f"runs/{source.id}/demonstrations/1.npz")  # fmt: skip
        s.add(demo)
        save_trajectories(artifacts.path(demo.array_path), [f.point_reach_trajectory(7)], {"task": "point-reach"})
        new = f.run(s, admin)
        new.config = to_dict(tiny_config(tmp_path, steps=200, demos=0, init_from=f"run:{source.id}"))
        gone = f.run(s, admin)
        gone.config = to_dict(tiny_config(tmp_path, steps=200, demos=0, init_from="run:99999"))
        # Only the two new runs are for this worker to train.
        request(s, source, RunAction.STOP)
        assert source.status is RunStatus.STOPPED
        ids = new.id, gone.id
    worker = Worker(settings, "w")
    worker.run_forever(render=False, once=True)
    worker.run_forever(render=False, once=True)
    with factory() as s:
        done, failed = s.get(Run, ids[0]), s.get(Run, ids[1])
        assert done is not None and done.status is RunStatus.COMPLETED, done.error
        assert failed is not None and failed.status is RunStatus.FAILED
        assert "init-from: run 99999 does not exist" in (failed.error or "")
    state = load_checkpoint(artifacts.run_dir(ids[0]))["trainer"]
    assert state["imported"] == {"feedback/imported_demonstrations": 1.0, "feedback/imported_answers": 3.0}
    taken = [a[2] for a in state["prefs"]["answers"][:3]]
    assert taken == [FIRST, f.SECOND, f.CANT_TELL]
    assert len(state["demos"]["trajectories"]) == 1
