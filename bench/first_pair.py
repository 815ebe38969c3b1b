"""Time to the first pair: a teacher creates a run of a task whose pre-training was warmed
before (``ailp pretrain``), with the service's default settings, and waits for a pair whose
clips are ready. Also the same wait without a warm cache, for comparison (``--cold``).

    .venv/bin/python bench/first_pair.py --task button-press
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.machine import machine_info  # noqa: E402
from tests.processes import free_port, wait_healthy  # noqa: E402

ADMIN = "ailp_bench-first-pair"


def first_pair_seconds(task: str, tmp: Path, warm: bool, timeout: float) -> dict[str, object]:
    env = {**os.environ, "DATABASE_URL": f"sqlite:///{tmp / 'db.sqlite'}", "ARTIFACT_DIR": str(tmp / "art"),
           "DATA_DIR": str(tmp / "data"), "ADMIN_TOKEN": ADMIN, "PREWARM_SEEDS": "0"}  # fmt: skip
    out: dict[str, object] = {"warm": warm}
    if warm:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "backend.cli", "pretrain", "--task", task, "--seeds", "0"], env=env,
                       cwd=ROOT, check=True, stdout=subprocess.DEVNULL)  # fmt: skip
        out["pretrain_seconds"] = round(time.perf_counter() - t0, 1)
    port = free_port()
    env["PORT"] = str(port)
    with (tmp / "serve.log").open("wb") as log:
        serve = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, cwd=ROOT, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    http = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30)
    try:
        wait_healthy(base)
        t0 = time.perf_counter()
        run = http.post("/api/runs", json={"task": task}).json()
        out["seed"] = run["config"]["seed"]
        while time.perf_counter() - t0 < timeout:
            nq = http.get("/api/queries/next", params={"run_id": run["id"]}).json()
            if nq["query"] is not None:
                out["first_pair_seconds"] = round(time.perf_counter() - t0, 1)
                break
            time.sleep(0.5)
        else:
            out["first_pair_seconds"] = None  # not within the timeout
            out["progress"] = http.get(f"/api/runs/{run['id']}").json()["phase_done"]
    finally:
        os.killpg(serve.pid, 15)
        serve.wait(120)
        http.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="button-press")
    p.add_argument("--cold", action="store_true", help="also measure without a warm cache")
    p.add_argument("--timeout", type=float, default=900.0)
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "first_pair.json"))
    args = p.parse_args()
    results = []
    for warm in [True] + ([False] if args.cold else []):
        with tempfile.TemporaryDirectory() as d:
            results.append(first_pair_seconds(args.task, Path(d), warm, args.timeout))
        print(json.dumps(results[-1]), flush=True)
    summary = {"task": args.task, "machine": machine_info(), "results": results}
    Path(args.out).write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
