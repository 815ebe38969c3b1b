"""``ailp serve``, ``ailp worker`` and ``ailp oracle`` as a user starts them."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
from sqlalchemy import create_engine, func, select

from storage.models import CheckpointRecord, Run, RunStatus
from tests.processes import free_port, wait_until

AILP = [sys.executable, "-m", "backend.cli"]


def _env(tmp: Path, **extra: str) -> dict[str, str]:
    return {**os.environ, "DATABASE_URL": f"sqlite:///{tmp / 'ailp.db'}", "ARTIFACT_DIR": str(tmp / "art"),
            "DATA_DIR": str(tmp / "data"), **extra}  # fmt: skip


TRAINING_RUN = {"task": "point-reach", "steps": 100_000, "config": {"sac": {"hidden_sizes": [32, 32], "batch_size": 32},
                "pretrain": {"random_steps": 50, "entropy_steps": 100}}}  # fmt: skip


def _run(port: int, token: str, run_id: int) -> dict:
    r = httpx.get(f"http://127.0.0.1:{port}/api/runs/{run_id}", headers={"Authorization": f"Bearer {token}"})
    return dict(r.json())


def _follow_events(port: int, token: str, run_id: int) -> None:
    url = f"http://127.0.0.1:{port}/api/runs/{run_id}/events"
    with contextlib.suppress(httpx.HTTPError), httpx.stream("GET", url, headers={"Authorization": f"Bearer {token}"},
                                                             timeout=None) as r:  # fmt: skip
        for _ in r.iter_lines():
            pass


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def test_serve_prints_the_admin_token_once_starts_a_worker_and_stops_cleanly(tmp_path: Path) -> None:
    port = free_port()
    env = _env(tmp_path, PORT=str(port))
    proc = subprocess.Popen([*AILP, "serve"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("ailp: admin token (shown once): ailp_")
        token = first.rsplit(" ", 1)[1].strip()
        assert "127.0.0.1" in proc.stdout.readline()  # bound to loopback by default
        for _ in range(100):
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/api/me", headers={"Authorization": f"Bearer {token}"})
                break
            except httpx.HTTPError:
                time.sleep(0.2)
        assert r.status_code == 200 and r.json()["role"] == "admin"
        workers = _children(proc.pid)
        assert len(workers) == 1  # one training worker by default
        run = httpx.post(f"http://127.0.0.1:{port}/api/runs", headers={"Authorization": f"Bearer {token}"},
                         json=TRAINING_RUN).json()  # fmt: skip
        wait_until(lambda: _run(port, token, run["id"])["env_steps"] > 0, 120, "the worker training")
        # A dashboard's open event stream must not hold the shutdown up.
        threading.Thread(target=_follow_events, args=(port, token, run["id"]), daemon=True).start()
        time.sleep(1)
    finally:
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(120)
        stopped_in = time.monotonic() - t0
    assert stopped_in < 10, f"ailp serve took {stopped_in:.1f} s to exit"
    engine = create_engine(env["DATABASE_URL"])
    with engine.connect() as conn:
        status, steps = conn.execute(select(Run.status, Run.env_steps).where(Run.id == run["id"])).one()
        checkpointed = conn.scalar(
            select(func.max(CheckpointRecord.env_steps)).where(CheckpointRecord.run_id == run["id"])
        )
    engine.dispose()
    assert status == RunStatus.QUEUED and checkpointed == steps > 0  # checkpointed and handed back
    for w in workers:
        assert not Path(f"/proc/{w}").exists() or "zombie" in Path(f"/proc/{w}/status").read_text()
    # Second start: same database, no new token printed.
    again = subprocess.run([*AILP, "admin-token"], env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and again.stdout.startswith("ailp_") and again.stdout.strip() != token


def test_service_commands_give_one_line_errors(tmp_path: Path) -> None:
    cases = [
        ([*AILP, "serve"], _env(tmp_path, PORT="99999"), "PORT"),
        ([*AILP, "oracle", "--api", "http://127.0.0.1:9", "--token", "x"], _env(tmp_path), "--api"),
        ([*AILP, "oracle", "--api", "http://x", "--token", "x", "--teacher", "nobody"], _env(tmp_path), "--teacher"),
        ([*AILP, "oracle", "--token", "x"], _env(tmp_path), "--api"),
        ([*AILP, "worker", "--once"], _env(tmp_path, WORKER_DEVICE="tpu"), "WORKER_DEVICE"),
        ([*AILP, "tokens", "revoke", "999"], _env(tmp_path), "TOKEN_ID"),
    ]
    for cmd, env, flag in cases:
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (cmd, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ailp: error:") and flag in lines[0], r.stderr


def test_tokens_can_be_listed_and_revoked_from_the_cli(tmp_path: Path) -> None:
    from backend.service.auth import create_user
    from storage.db import make_engine, make_sessionmaker, migrate, transaction
    from storage.models import Role

    env = _env(tmp_path)
    engine = make_engine(env["DATABASE_URL"])
    migrate(engine)
    with transaction(make_sessionmaker(engine)) as s:
        create_user(s, "admin", Role.ADMIN)
        _, token = create_user(s, "Ada", Role.TEACHER)
    engine.dispose()
    listed = subprocess.run([*AILP, "tokens", "list"], env=env, capture_output=True, text=True, timeout=120)
    assert listed.returncode == 0, listed.stderr
    (line,) = [x for x in listed.stdout.splitlines() if "\tAda\t" in x]
    token_id, prefix = line.split("\t")[:2]
    assert token.startswith(prefix) and "revoked=-" in line
    done = subprocess.run([*AILP, "tokens", "revoke", token_id], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "revoked" in done.stdout
    live = subprocess.run([*AILP, "tokens", "list", "--live"], env=env, capture_output=True, text=True, timeout=120)
    assert "\tAda\t" not in live.stdout and "\tadmin\t" in live.stdout
