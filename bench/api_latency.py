"""API latency: simulated teachers on loopback answer a pair and fetch the next, as fast as they can.

Starts a real ``ailp serve`` (no workers) on SQLite and on PostgreSQL, fills a run with ready
pairs, and times answer-then-next-query round trips from N concurrent teacher threads.

    .venv/bin/python bench/api_latency.py --teachers 20 --rounds 30
    .venv/bin/python bench/api_latency.py --explanation off on --out bench/results/strip_cost.json

``--pg-synchronous-commit off`` runs PostgreSQL without waiting for the disk's flush at commit:
a diagnosis of how much of the tail is the flush, never a setting for a service (an acknowledged
answer could be lost).

``--explanation on`` stores with every pair the learner's explanation (the label page's strip:
2 clips x 250 steps of reward, the prediction and the selection score) and lets teachers see it
(``feedback.show_prediction``), so the cost of serving the strip is the difference.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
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
from storage.models import QueryItem, QueryRecord, Role, RunAccess  # noqa: E402
from tests import factories as f  # noqa: E402
from tests.processes import free_port, wait_healthy  # noqa: E402

ADMIN = "ailp_bench-admin"


def _explanation(rng: np.random.Generator) -> dict[str, Any]:
    from backend.learner.explanation import QueryExplanation, explanation_to_json

    rewards = tuple(tuple(float(f"{v:.4g}") for v in rng.normal(size=250)) for _ in range(2))
    return explanation_to_json(QueryExplanation(rewards, None, 0.62, (0, 1), "entropy", 0.66))


def _fill(url: str, artifacts: ArtifactStore, n_queries: int, teachers: int, explain: bool = False) -> list[str]:
    engine = make_engine(url)
    migrate(engine)
    factory = make_sessionmaker(engine)
    tokens = []
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN, "admin")
        run = f.run(s, admin)
        if explain:
            run.config = {**run.config, "feedback": {"show_prediction": True}}
        rng = np.random.default_rng(0)
        base = f.query(s, artifacts, run, 0)
        base.explanation = _explanation(rng) if explain else None
        s.add_all(
            QueryRecord(
                run_id=run.id,
                items=[QueryItem(position=k, trajectory_id=it.trajectory_id) for k, it in enumerate(base.items)],
                ready=True,
                priority=-i,
                explanation=_explanation(rng) if explain else None,
            )
            for i in range(1, n_queries)
        )
        for i in range(teachers):
            u, tok = f.user(s, Role.TEACHER, f"t{i}")
            s.add(RunAccess(user_id=u.id, run_id=run.id))
            tokens.append(tok)
    engine.dispose()
    return tokens


def _server_ms(*responses: httpx.Response) -> float:
    """The app's own time for these responses (their ``Server-Timing: app;dur=``), in ms."""
    total = 0.0
    for r in responses:
        for part in r.headers.get("server-timing", "").split(","):
            name, _, dur = part.strip().partition(";dur=")
            if name == "app" and dur:
                total += float(dur)
    return total


def _teacher(
    api: str,
    token: str,
    rounds: int,
    out: list[float],
    errors: list[str],
    think_ms: float,
    seed: int,
    combined: bool,
    server: list[float],
    calls: list[tuple[float, float]],
) -> None:
    rng = np.random.default_rng(seed)
    with httpx.Client(base_url=api, headers={"Authorization": f"Bearer {token}"}, timeout=30) as c:
        q = c.get("/api/queries/next").json()["query"]
        for _ in range(rounds):
            if think_ms > 0:  # watching the clips and deciding
                time.sleep(rng.uniform(0.5, 1.5) * think_ms / 1000)
            if q is None:
                errors.append("queue ran dry")
                return
            t0 = time.perf_counter()
            body = {"response": f.FIRST, "time_taken_ms": 900}
            if combined:
                r = c.post(f"/api/queries/{q['id']}/answer-and-next", json=body)
                out.append(time.perf_counter() - t0)
                server.append(_server_ms(r))
                if r.status_code != 200:
                    errors.append(str(r.status_code))
                q = r.json()["next"]["query"]
                continue
            r = c.post(f"/api/queries/{q['id']}/answer", json=body)
            t1 = time.perf_counter()
            nxt = c.get("/api/queries/next")
            out.append(time.perf_counter() - t0)
            calls.append((t1 - t0, out[-1] - (t1 - t0)))
            server.append(_server_ms(r, nxt))
            if r.status_code != 200 or nxt.status_code != 200:
                errors.append(f"{r.status_code} {nxt.status_code}")
            q = nxt.json()["query"]


def measure(
    kind: str, url: str, teachers: int, rounds: int, think_ms: float, combined: bool, tmp: Path, explain: bool = False
) -> dict[str, Any]:
    artifacts = ArtifactStore(tmp / "art")
    tokens = _fill(url, artifacts, teachers * (rounds + 2), teachers, explain)
    port = free_port()
    env = {**os.environ, "DATABASE_URL": url, "ARTIFACT_DIR": str(tmp / "art"), "DATA_DIR": str(tmp / "data"),
           "ADMIN_TOKEN": ADMIN, "PORT": str(port), "WORKERS": "0"}  # fmt: skip
    log = (tmp / f"serve-{kind}.log").open("wb")
    proc = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, stdout=log, stderr=log, cwd=ROOT)
    api = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(api)
        lat: list[float] = []
        errors: list[str] = []
        server: list[float] = []
        calls: list[tuple[float, float]] = []
        threads = [
            threading.Thread(target=_teacher, args=(api, t, rounds, lat, errors, think_ms, i, combined, server, calls))
            for i, t in enumerate(tokens)
        ]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(30)
        log.close()
    ms = np.array(lat) * 1000
    return {
        "database": kind,
        "teachers": teachers,
        "think_ms": think_ms,
        "calls": "answer-and-next" if combined else "answer, next",
        "explanation": explain,
        "round_trips": len(lat),
        "errors": len(errors),
        "p50_ms": round(float(np.percentile(ms, 50)), 1),
        "p90_ms": round(float(np.percentile(ms, 90)), 1),
        "p99_ms": round(float(np.percentile(ms, 99)), 1),
        "max_ms": round(float(ms.max()), 1),
        # The app's own share of a round trip (Server-Timing), the rest being the network, the
        # server's HTTP layer and the clients, which share this machine's cores.
        "server_p50_ms": round(float(np.percentile(server, 50)), 1),
        "server_p99_ms": round(float(np.percentile(server, 99)), 1),
        "answers_per_second": round(len(lat) / wall, 1),
        # Each call of the pair on its own: the label page shows the prefetched pair once its
        # answer is saved, and fetches the next one behind it.
        **_per_call(calls),
    }


def _per_call(calls: list[tuple[float, float]]) -> dict[str, float]:
    if not calls:
        return {}
    answer_ms, next_ms = (np.array(c) * 1000 for c in zip(*calls, strict=True))
    return {
        "answer_p50_ms": round(float(np.percentile(answer_ms, 50)), 1),
        "answer_p99_ms": round(float(np.percentile(answer_ms, 99)), 1),
        "next_p50_ms": round(float(np.percentile(next_ms, 50)), 1),
        "next_p99_ms": round(float(np.percentile(next_ms, 99)), 1),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--teachers", type=int, default=20)
    p.add_argument("--rounds", type=int, default=30, help="answer-then-next round trips per teacher")
    p.add_argument(
        "--think-ms",
        type=float,
        nargs="+",
        default=[0.0, 2000.0],
        help="mean time a teacher takes per pair (0: answer as fast as possible)",
    )
    p.add_argument("--databases", nargs="+", default=["sqlite", "postgresql"], choices=["sqlite", "postgresql"])
    p.add_argument(
        "--explanation",
        nargs="+",
        default=["off"],
        choices=["off", "on"],
        help="serve each pair without, or with, the learner's explanation (the strip)",
    )
    p.add_argument(
        "--pg-synchronous-commit",
        choices=["on", "off"],
        default="on",
        help="diagnosis only: off measures PostgreSQL without the commit's disk flush",
    )
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "api_latency.json"))
    args = p.parse_args()
    results = []
    grid = [
        (k, t, c, e) for k in args.databases for t in args.think_ms for c in (False, True) for e in args.explanation
    ]
    for kind, think, combined, explain in grid:
        with tempfile.TemporaryDirectory() as d, scratch_database(kind, Path(d)) as url:
            if kind == "postgresql" and args.pg_synchronous_commit == "off":
                url = url.replace("?options=", "?options=-csynchronous_commit%3Doff%20")
            results.append(measure(kind, url, args.teachers, args.rounds, think, combined, Path(d), explain == "on"))
            results[-1]["synchronous_commit"] = args.pg_synchronous_commit if kind == "postgresql" else None
        print(json.dumps(results[-1]))
    Path(args.out).write_text(json.dumps({"machine": machine_info(), "results": results}, indent=2) + "\n")


if __name__ == "__main__":
    main()
