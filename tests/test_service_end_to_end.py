"""The service end to end, with real processes: ``ailp serve``, ``ailp worker`` and ``ailp oracle``
teach a point-reach run over HTTP; the worker is SIGKILLed mid-run and restarted."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import torch
from sqlalchemy import create_engine, func, select

from storage.models import CheckpointRecord, EventRecord, LabelRecord, Run
from tests.processes import free_port, wait_healthy, wait_until

ADMIN = "ailp_e2e-admin"
RUN = {
    "task": "point-reach",
    "steps": 2400,
    "demos": 1,
    "prefs_per_round": 6,
    "query_interval": 300,
    "config": {
        "checkpoint_interval": 300,
        "sac": {"hidden_sizes": [32, 32], "batch_size": 32},
        "ldre": {"hidden_sizes": [16, 16], "batch_size": 32, "update_interval": 10},
        "pretrain": {"random_steps": 200, "entropy_steps": 200},
        "eval": {"interval": 800, "episodes": 5},
    },
}


def _ailp(*args: str, env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    # Own session: SIGKILL reaches the worker's renderer child too, like a power loss.
    with log.open("ab") as out:
        return subprocess.Popen([sys.executable, "-m", "backend.cli", *args], env=env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip


def _kill(p: subprocess.Popen[bytes], sig: int = signal.SIGKILL) -> None:
    if p.poll() is None:
        os.killpg(p.pid, sig)
    p.wait(60)


def test_teach_kill_resume_over_http(database_url: str, tmp_path: Path) -> None:
    port = free_port()
    env = {
        **os.environ,
        "DATABASE_URL": database_url,
        "ARTIFACT_DIR": str(tmp_path / "artifacts"),
        "DATA_DIR": str(tmp_path / "data"),
        "ADMIN_TOKEN": ADMIN,
        "PORT": str(port),
        "WORKERS": "0",
        "HEARTBEAT_SECONDS": "0.5",
        "POLL_SECONDS": "0.3",
        "CLIP_WIDTH": "64",
        "CLIP_HEIGHT": "48",
        "WORKER_THREADS": "1",
        "UNDO_WINDOW_SECONDS": "0",  # the final state must hold every label (no late undo window)
    }
    api = f"http://127.0.0.1:{port}"
    http = httpx.Client(base_url=api, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30)
    db = create_engine(database_url)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(_ailp("serve", env=env, log=tmp_path / "serve.log"))

        wait_healthy(api)
        run = http.post("/api/runs", json=RUN)
        assert run.status_code == 201, run.text
        rid = run.json()["id"]
        oracle_token = http.post(f"/api/runs/{rid}/invites", json={"name": "bot", "role": "oracle"}).json()["token"]
        worker = _ailp("worker", "--name", "w1", env=env, log=tmp_path / "worker1.log")
        procs.append(worker)
        procs.append(_ailp("oracle", "--api", api, "--token", oracle_token, "--run", str(rid),
                           env=env, log=tmp_path / "oracle.log"))  # fmt: skip

        def progressed() -> bool:
            with db.connect() as c:
                ck = c.scalar(select(func.max(CheckpointRecord.env_steps)).where(CheckpointRecord.run_id == rid))
                n = c.scalar(select(func.count()).select_from(LabelRecord))
            return ck is not None and ck >= 1000 and n >= 12

        wait_until(progressed, 240, "checkpoints and labels")
        _kill(worker)  # power loss: no chance to checkpoint or release
        with db.connect() as c:
            last_ck = c.scalar(select(func.max(CheckpointRecord.env_steps)).where(CheckpointRecord.run_id == rid))
            labels_at_kill = c.scalar(select(func.count()).select_from(LabelRecord))
            status = c.scalar(select(Run.status).where(Run.id == rid))
        assert status == "running" and last_ck is not None

        procs.append(_ailp("worker", "--name", "w1", env=env, log=tmp_path / "worker2.log"))

        def finished() -> str | None:
            s = http.get(f"/api/runs/{rid}").json()["status"]
            return s if s in ("completed", "failed", "stopped") else None

        assert wait_until(finished, 300, "the run to finish") == "completed", (tmp_path / "worker2.log").read_text()

        log2 = (tmp_path / "worker2.log").read_text()
        resumed_at = int(re.search(rf"run {rid}: at env step (\d+)", log2).group(1))  # type: ignore[union-attr]
        assert resumed_at == last_ck > 0  # from the last checkpoint, not from scratch
        with db.connect() as c:
            recovered = c.scalars(select(EventRecord.payload).where(EventRecord.kind == "recovered")).all()
            labels = c.execute(select(LabelRecord.id, LabelRecord.used_gen, LabelRecord.created_at)).all()
        assert recovered[-1]["restored_gen"] >= 0
        assert len(labels) >= labels_at_kill
        # No acknowledged label is lost: every one, those given before the kill and those that
        # raced the completion included, is in the final checkpoint (a later one is refused).
        unused = [lab for lab in labels if lab.used_gen is None]
        assert not unused
        state = torch.load(tmp_path / "artifacts" / "runs" / str(rid) / "checkpoint.pt", weights_only=False)
        assert len(state["trainer"]["prefs"]["answers"]) == len(labels)
        # Evaluation metrics and the LDRE's preference loss are in the database.
        metrics = http.get(f"/api/runs/{rid}/metrics").json()["series"]
        assert len(metrics["eval/success"]) >= 3
        assert len(metrics["train/ldre_pref_loss"]) >= 1  # the LDRE trained on the labels
        counts = http.get(f"/api/runs/{rid}").json()["feedback"]
        assert counts["labels_used"] == len(labels) - len(unused)
        # The taught policy leaves the service: its best evaluation's, exported over HTTP and evaluated.
        policy = tmp_path / "best.pt"
        cli = [sys.executable, "-m", "backend.cli"]
        got = subprocess.run([*cli, "export", "--api", api, "--token", ADMIN, "--run", str(rid), "--which", "best",
                              "--out", str(policy)], env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert got.returncode == 0 and policy.is_file(), got.stderr
        ev = subprocess.run([*cli, "eval", "--policy", str(policy), "--episodes", "2"], env=env, capture_output=True,
                            text=True, timeout=300)  # fmt: skip
        assert ev.returncode == 0 and '"task": "point-reach"' in ev.stdout, ev.stderr
        # And what it was taught: every label, with the episodes they judge, as an hf dataset.
        taught = tmp_path / "taught"
        got = subprocess.run([*cli, "export", "--api", api, "--token", ADMIN, "--run", str(rid), "--format", "hf",
                              "--out", str(taught)], env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
        assert got.returncode == 0, got.stderr
        from backend.teaching_data.hf import read_hf

        exported = read_hf(taught)
        assert len(exported.queries()) == len(labels) and exported.info.task == "point-reach"
        refused = subprocess.run([*cli, "export", "--api", api, "--token", "ailp_nobody", "--run", str(rid),
                                  "--out", str(tmp_path / "no.pt")], env=env, capture_output=True, text=True,
                                 timeout=120)  # fmt: skip
        assert refused.returncode == 2 and "--token" in refused.stderr and not (tmp_path / "no.pt").exists()
    finally:
        for p in reversed(procs):
            _kill(p, signal.SIGTERM)
        http.close()
        db.dispose()
