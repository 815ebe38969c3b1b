"""Hardening figures of a real ``ailp serve`` (SQLite, one worker):

- the API process's memory (VmRSS before, VmHWM peak after) while it refuses decompression
  bombs: .npz files of a few hundred kB that inflate to 256 MiB and 1 GiB;
- seconds from SIGTERM to exit while its worker trains a run and a dashboard's event stream is
  open, and whether the run was checkpointed and handed back.

    .venv/bin/python bench/shutdown_and_uploads.py
"""

from __future__ import annotations

import io
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from sqlalchemy import create_engine, func, select

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from storage.models import CheckpointRecord, Run  # noqa: E402
from tests.processes import free_port, wait_healthy, wait_until  # noqa: E402

ADMIN = "ailp_bench-admin"
RUN = {
    "task": "point-reach",
    "steps": 1_000_000,
    "config": {
        "sac": {"hidden_sizes": [64, 64], "batch_size": 64},
        "pretrain": {"random_steps": 100, "entropy_steps": 200},
    },
}


def _kib(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise KeyError(key)


def _bomb(n_floats: int) -> bytes:
    """A trajectory file with every array, whose ``obs`` (zeros) inflates to ``8 n`` bytes."""
    t = n_floats // 4
    buf = io.BytesIO()
    np.savez_compressed(buf, lengths=np.array([t]), obs=np.zeros((t, 4)), actions=np.zeros((1, 2)),
                        next_obs=np.zeros((1, 4)), rewards=np.zeros(1), successes=np.zeros(1),
                        terminated=np.zeros(1), qpos=np.zeros((2, 2)), qvel=np.zeros((2, 2)))  # fmt: skip
    return buf.getvalue()


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", type=Path, default=ROOT, help="checkout whose `ailp serve` to run (e.g. an old commit)")
    ap.add_argument("--out", default="shutdown_and_uploads.json", help="file name under bench/results/")
    ap.add_argument("--term-wait", type=float, default=300, help="seconds to wait for exit after SIGTERM, then kill")
    args = ap.parse_args()
    out: dict[str, Any] = {"cpu": platform.processor() or platform.machine(), "code": str(args.code)}
    flags = Path("/proc/cpuinfo").read_text().split("flags")[1].split("\n")[0]
    out["cpu_flags"] = sorted(f for f in flags.split() if f.startswith(("avx", "amx")))
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "DATABASE_URL": f"sqlite:///{d}/ailp.db", "ARTIFACT_DIR": f"{d}/art",
               "DATA_DIR": f"{d}/data", "ADMIN_TOKEN": ADMIN, "PORT": str(free_port()), "WORKERS": "1"}  # fmt: skip
        base = f"http://127.0.0.1:{env['PORT']}"
        h = {"Authorization": f"Bearer {ADMIN}"}
        serve = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, cwd=args.code,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        try:
            wait_healthy(base)
            run = httpx.post(f"{base}/api/runs", headers=h, json=RUN).json()
            uploads = []
            for n in (2**25, 2**27):  # 256 MiB and 1 GiB of float64 zeros
                data = _bomb(n)
                rss = _kib(serve.pid, "VmRSS")
                t0 = time.perf_counter()
                r = httpx.post(f"{base}/api/runs/{run['id']}/demonstrations", headers=h,
                               files={"file": ("bomb.npz", data)}, timeout=120)  # fmt: skip
                uploads.append({"file_kb": round(len(data) / 1024), "inflates_to_mib": n * 8 // 2**20,
                                "status": r.status_code, "ms": round(1000 * (time.perf_counter() - t0), 1),
                                "rss_before_mb": round(rss / 1024), "peak_rss_after_mb":
                                round(_kib(serve.pid, "VmHWM") / 1024)})  # fmt: skip
            out["uploads"] = uploads
            wait_until(lambda: httpx.get(f"{base}/api/runs/{run['id']}", headers=h).json()["env_steps"] > 500, 300)

            def follow() -> None:
                try:
                    with httpx.stream("GET", f"{base}/api/runs/{run['id']}/events", headers=h, timeout=None) as s:
                        for _ in s.iter_lines():
                            pass
                except httpx.HTTPError:
                    pass

            threading.Thread(target=follow, daemon=True).start()
            time.sleep(1)
        finally:
            t0 = time.monotonic()
            serve.send_signal(signal.SIGTERM)
            try:
                serve.wait(args.term_wait)
            except subprocess.TimeoutExpired:
                serve.kill()
                serve.wait()
            out["sigterm_to_exit_s"] = round(time.monotonic() - t0, 2)
            out["killed_after_term_wait"] = serve.returncode == -signal.SIGKILL
        engine = create_engine(env["DATABASE_URL"])
        with engine.connect() as c:
            status, steps = c.execute(select(Run.status, Run.env_steps).where(Run.id == run["id"])).one()
            ck = c.scalar(select(func.max(CheckpointRecord.env_steps)).where(CheckpointRecord.run_id == run["id"]))
        engine.dispose()
        out["after_exit"] = {"status": str(status), "env_steps": steps, "last_checkpoint_env_steps": ck}
    print(json.dumps(out, indent=2))
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / args.out).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
