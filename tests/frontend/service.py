"""The real service (API, worker and built UI) in another process, as the browser tests drive
it: SQLite in a temporary folder, one admin token, and a warm pre-training cache for the seeds
the test's runs will take, so that their first queries come within seconds."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.processes import free_port, wait_healthy

ROOT = Path(__file__).resolve().parents[2]
FRONTEND = ROOT / "frontend"
ADMIN = "ailp_browser-admin"


@dataclass(frozen=True)
class Service:
    base: str
    env: dict[str, str]
    db_url: str
    log: Path


@contextmanager
def running_service(tmp_path: Path, config: dict[str, Any], warm_seeds: str, workers: int = 1) -> Iterator[Service]:
    assert (FRONTEND / "dist" / "index.html").is_file(), "the UI is not built: run scripts/setup.sh"
    assert shutil.which("chromium") or Path("/usr/bin/chromium").exists(), "Debian chromium is not installed"
    port = free_port()
    db_url = f"sqlite:///{tmp_path / 'ailp.db'}"
    env = {**os.environ, "DATABASE_URL": db_url, "ARTIFACT_DIR": str(tmp_path / "art"),
           "DATA_DIR": str(tmp_path / "data"), "ADMIN_TOKEN": ADMIN, "PORT": str(port),
           "WORKERS": str(workers), "WORKER_THREADS": "1", "HEARTBEAT_SECONDS": "0.5", "POLL_SECONDS": "0.3",
           "UNDO_WINDOW_SECONDS": "20"}  # fmt: skip
    # A warm pre-training cache, as `ailp pretrain` leaves it, for seeds no run holds: a new run
    # without a seed takes one (a cold choice would be seed 0) and starts learning at once.
    (tmp_path / "pretrain.json").write_text(json.dumps({k: config[k] for k in ("sac", "pretrain")}))
    warm = subprocess.run([sys.executable, "-m", "backend.cli", "pretrain", "--task", "point-reach",
                           "--seeds", warm_seeds, "--config", str(tmp_path / "pretrain.json")], env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert warm.returncode == 0 and '"cache": "warmed"' in warm.stdout, warm.stdout + warm.stderr
    log_path = tmp_path / "serve.log"
    log = log_path.open("wb")
    serve = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(base)
        yield Service(base, env, db_url, log_path)
    finally:
        os.killpg(serve.pid, signal.SIGTERM)
        serve.wait(120)
        log.close()


def run_script(service: Service, script: str, out: Path, config: dict[str, Any]) -> dict[str, Any]:
    """Runs a Playwright script of frontend/e2e against the service; returns its result.json."""
    if out.exists():
        shutil.rmtree(out)
    run = subprocess.run(
        ["node", f"e2e/{script}"],
        cwd=FRONTEND,
        env={**service.env, "BASE_URL": service.base, "OUT_DIR": str(out), "RUN_CONFIG": json.dumps(config)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr + service.log.read_text()[-3000:]
    result: dict[str, Any] = json.loads((out / "result.json").read_text())
    return result
