"""The runs list with many runs: time ``GET /api/runs`` (its first page and a later one) on a
real ``ailp serve`` with SQLite and with PostgreSQL.

Each run holds queries in every state and standing labels, so the feedback counts of the page
have something to count (they are one grouped query per table, whatever the page's size).

    .venv/bin/python bench/runs_list.py --runs 1000 --requests 200
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.databases import scratch_database  # noqa: E402
from bench.machine import machine_info  # noqa: E402
from storage.artifacts import ArtifactStore  # noqa: E402
from storage.db import make_engine, make_sessionmaker, migrate, transaction  # noqa: E402
from storage.models import LabelRecord, QueryItem, QueryRecord, QueryStatus, Role, Run  # noqa: E402
from tests import factories as f  # noqa: E402
from tests.processes import free_port, wait_healthy  # noqa: E402

ADMIN = "ailp_bench-admin"
STATES = (QueryStatus.PENDING, QueryStatus.LEASED, QueryStatus.ANSWERED, QueryStatus.ANSWERED)


def _fill(url: str, artifacts: ArtifactStore, runs: int) -> str:
    engine = make_engine(url)
    migrate(engine)
    factory = make_sessionmaker(engine)
    with transaction(factory) as s:
        admin, token = f.user(s, Role.ADMIN, "admin")
        first = f.run(s, admin)
        base = f.query(s, artifacts, first, 0)
        pair = [it.trajectory_id for it in base.items]
        for _ in range(runs - 1):
            run = Run(name="r", task="point-reach", method="ailp", config={"task": "point-reach", "steps": 1000},
                      owner_id=admin.id)  # fmt: skip
            s.add(run)
            s.flush()
            for st in STATES:
                q = QueryRecord(run_id=run.id, status=st, ready=True,
                                items=[QueryItem(position=k, trajectory_id=t) for k, t in enumerate(pair)])  # fmt: skip
                s.add(q)
                s.flush()
                if st is QueryStatus.ANSWERED:
                    s.add(LabelRecord(query_id=q.id, run_id=run.id, user_id=admin.id, response=f.FIRST,
                                      response_version=1, time_taken_ms=900))  # fmt: skip
    engine.dispose()
    return token


def measure(kind: str, url: str, runs: int, requests: int, limit: int, tmp: Path) -> dict[str, Any]:
    token = _fill(url, ArtifactStore(tmp / "art"), runs)
    port = free_port()
    env = {**os.environ, "DATABASE_URL": url, "ARTIFACT_DIR": str(tmp / "art"), "DATA_DIR": str(tmp / "data"),
           "ADMIN_TOKEN": ADMIN, "PORT": str(port), "WORKERS": "0"}  # fmt: skip
    log = (tmp / f"serve-{kind}.log").open("wb")
    proc = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, stdout=log, stderr=log, cwd=ROOT)
    api = f"http://127.0.0.1:{port}"
    out: dict[str, Any] = {"database": kind, "runs": runs, "limit": limit, "requests": requests}
    try:
        wait_healthy(api)
        with httpx.Client(base_url=api, headers={"Authorization": f"Bearer {token}"}, timeout=30) as c:
            first = c.get("/api/runs", params={"limit": limit}).raise_for_status().json()
            assert len(first["runs"]) == min(limit, runs) and first["runs"][0]["feedback"]["labels"] == {"first": 2}
            later = {"limit": limit, "before": first["runs"][-1]["id"] - 3 * limit}
            for name, params in (("first_page", {"limit": limit}), ("later_page", later)):
                for _ in range(5):  # warm
                    c.get("/api/runs", params=params)
                ms = []
                for _ in range(requests):
                    t0 = time.perf_counter()
                    r = c.get("/api/runs", params=params)
                    ms.append((time.perf_counter() - t0) * 1000)
                    assert r.status_code == 200
                a = np.array(ms)
                out[name] = {"p50_ms": round(float(np.percentile(a, 50)), 1),
                             "p99_ms": round(float(np.percentile(a, 99)), 1),
                             "mean_ms": round(statistics.fmean(ms), 1)}  # fmt: skip
    finally:
        proc.terminate()
        proc.wait(30)
        log.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--requests", type=int, default=200, help="timed requests per page")
    p.add_argument("--limits", type=int, nargs="+", default=[50, 200], help="page sizes to time")
    p.add_argument("--databases", nargs="+", default=["sqlite", "postgresql"], choices=["sqlite", "postgresql"])
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "runs_list.json"))
    args = p.parse_args()
    results = []
    for kind in args.databases:
        for limit in args.limits:
            with tempfile.TemporaryDirectory() as d, scratch_database(kind, Path(d)) as url:
                results.append(measure(kind, url, args.runs, args.requests, limit, Path(d)))
            print(json.dumps(results[-1]), flush=True)
    Path(args.out).write_text(json.dumps({"machine": machine_info(), "results": results}, indent=2) + "\n")


if __name__ == "__main__":
    main()
