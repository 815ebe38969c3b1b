"""Tele-operation against the real service: the gizmo's handler presses the button in
button-press-v3, the take is uploaded through the API with its physics states, stored, and a
worker's learner takes it (its demonstration count in the metrics)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, select

from backend.cli import main
from backend.learner.trajectory import load_trajectories
from storage.artifacts import ArtifactStore
from storage.models import DemonstrationRecord
from teacher_ui.app import TeleopApp
from teacher_ui.client import TeachClient
from teacher_ui.session import Pace, TeleopSession
from tests.processes import free_port, wait_healthy, wait_until
from tests.teacher_ui.driving import press_button
from tests.teacher_ui.test_session import replayed_hand_path

ADMIN = "ailp_teleop-admin"
RUN = {
    "task": "button-press",
    "steps": 1_000_000,
    "demos": 0,
    "prefs_per_round": 2,
    "query_interval": 100_000,
    "config": {
        "checkpoint_interval": 5000,
        "sac": {"hidden_sizes": [32, 32], "batch_size": 32},
        "ldre": {"hidden_sizes": [16, 16], "batch_size": 32, "update_interval": 10},
        "pretrain": {"random_steps": 200, "entropy_steps": 0},
        "eval": {"interval": 1_000_000, "episodes": 0},
    },
}


def test_a_teleoperated_demonstration_reaches_the_learner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    port = free_port()
    db_url = f"sqlite:///{tmp_path / 'teach.db'}"
    env = {**os.environ, "DATABASE_URL": db_url, "ARTIFACT_DIR": str(tmp_path / "artifacts"),
           "DATA_DIR": str(tmp_path / "data"), "ADMIN_TOKEN": ADMIN, "PORT": str(port), "WORKERS": "0",
           "HEARTBEAT_SECONDS": "0.5", "POLL_SECONDS": "0.3", "WORKER_THREADS": "1"}  # fmt: skip
    api = f"http://127.0.0.1:{port}"
    http = httpx.Client(base_url=api, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30)
    procs: list[subprocess.Popen[bytes]] = []
    app: TeleopApp | None = None

    def start(*args: str, log: str) -> None:
        with (tmp_path / log).open("ab") as out:
            procs.append(subprocess.Popen([sys.executable, "-m", "backend.cli", *args], env=env, stdout=out,
                                          stderr=subprocess.STDOUT, start_new_session=True))  # fmt: skip

    try:
        start("serve", log="serve.log")
        wait_healthy(api)
        created = http.post("/api/runs", json=RUN)
        assert created.status_code == 201, created.text
        rid = created.json()["id"]
        teacher = http.post(f"/api/runs/{rid}/invites", json={"name": "ana", "role": "teacher"}).json()["token"]
        start("worker", "--name", "w1", "--no-render", log="worker.log")
        # A run whose method never reads demonstrations is offered no recording, here either.
        pebble = http.post("/api/runs", json={"task": "button-press", "method": "pebble", "demos": 0}).json()["id"]
        os.environ["AILP_TOKEN"] = ADMIN
        try:
            assert main(["teleop", "--api", api, "--run", str(pebble)]) == 2
        finally:
            del os.environ["AILP_TOKEN"]
        assert "PEBBLE does not learn from demonstrations" in capsys.readouterr().err
        http.post(f"/api/runs/{pebble}/stop")

        client = TeachClient(api, teacher, rid)
        assert client.run()["task"] == "button-press"
        session = TeleopSession("button-press", seed=7)
        app = TeleopApp(session, client, f"Run {rid}", port=free_port())
        session.record()
        press_button(session, app.on_gizmo)  # the handler the gizmo calls
        assert session.save() is not None
        stored = app.upload()
        assert len(stored) == 1 and stored[0]["success"] and stored[0]["length"] == 250
        listed = http.get(f"/api/runs/{rid}/demonstrations").json()
        assert [(d["id"], d["success"]) for d in listed] == [(stored[0]["id"], True)]

        # Stored with its states, which re-create the path the teacher drove.
        with create_engine(db_url).connect() as c:
            key = c.scalar(select(DemonstrationRecord.array_path).where(DemonstrationRecord.id == stored[0]["id"]))
        demos, _ = load_trajectories(ArtifactStore(tmp_path / "artifacts").path(str(key)))
        d = demos[0]
        assert d.qpos.shape[0] == d.qvel.shape[0] == 251 and d.success
        recorded = np.concatenate([d.obs[:, 0:3], d.next_obs[-1:, 0:3]])
        np.testing.assert_allclose(replayed_hand_path("button-press", d), recorded, atol=2e-6)

        # A take that does not succeed is accepted too, and marked so (imperfect demonstrations
        # are part of the method).
        session.record()
        session.set_pace(Pace.REAL_TIME)  # the episode runs on without waiting for moves
        app.on_gizmo(session.target + np.array([0.0, 0.0, 0.05]))
        for _ in range(40):
            session.tick()
        assert session.stop() is not None and session.save() is not None
        failed = app.upload()
        assert len(failed) == 1 and not failed[0]["success"] and failed[0]["length"] == 40

        def learner_has_them() -> bool:
            m = http.get(f"/api/runs/{rid}/metrics", params={"name": ["feedback/demonstrations"]}).json()
            points = m["series"].get("feedback/demonstrations", [])
            return bool(points) and points[-1]["value"] == 2.0

        wait_until(learner_has_them, 240, "the worker's learner to count both demonstrations", every=1.0)
        assert all(d["used"] for d in http.get(f"/api/runs/{rid}/demonstrations").json())
    finally:
        if app is not None:
            app.stop()
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
