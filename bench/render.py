"""Clip rendering: seconds to render and encode one query (a pair, or k clips to rank or rate)
at the service's default settings, on an idle machine and while a worker trains a run beside it.

    .venv/bin/python bench/render.py --queries 5 --clips 2 4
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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.render.gl import choose_gl_backend  # noqa: E402

GL = choose_gl_backend("auto")  # before mujoco is imported

from backend.envs import make_env  # noqa: E402
from backend.learner.rollout import rollout  # noqa: E402
from backend.machine import machine_info  # noqa: E402
from backend.render import make_frame_renderer, render_clip  # noqa: E402
from backend.settings import Settings  # noqa: E402
from backend.worker.rendering import clip_settings  # noqa: E402


def time_queries(task: str, queries: int, clips: int, out: Path) -> list[float]:
    """Seconds to render each of ``queries`` queries of ``clips`` clips, one after another."""
    s = Settings()
    env = make_env(task, 0)
    rng = np.random.default_rng(0)
    trajs = [rollout(env, lambda o: rng.uniform(-1, 1, env.act_dim)) for _ in range(clips * queries)]
    env.close()
    times = []
    with make_frame_renderer(task, s.clip_width, s.clip_height, s.clip_quality == "fast") as r:
        render_clip(r, trajs[0], out / "warm.mp4", clip_settings(s))  # first-frame GL set-up not counted
        for i in range(queries):
            t0 = time.perf_counter()
            for j in range(clips * i, clips * (i + 1)):
                render_clip(r, trajs[j], out / f"{j}.mp4", clip_settings(s))
            times.append(time.perf_counter() - t0)
    return times


def _result(condition: str, clips: int, times: list[float]) -> dict[str, object]:
    med = float(np.median(times))
    return {"condition": condition, "clips": clips, "query_seconds": [round(t, 3) for t in times],
            "median_query_seconds": round(med, 3), "median_seconds_per_clip": round(med / clips, 3)}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="button-press")
    p.add_argument("--queries", type=int, default=5)
    p.add_argument("--clips", type=int, nargs="+", default=[2, 4], help="clips per query, one series each")
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "render.json"))
    args = p.parse_args()
    s = Settings()
    results = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for k in args.clips:
            results.append(_result("idle", k, time_queries(args.task, args.queries, k, tmp)))
            print(json.dumps(results[-1]))
        # A worker's training process at the paper's settings beside the renderer.
        env = {**os.environ, "AILP_PROGRESS": "0"}
        train = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "train", "--task", args.task, "--steps", "100000", "--quiet",
             "--out", str(tmp / "run")],
            env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=lambda: os.nice(s.train_niceness),  # as `ailp worker` runs its training loop
        )  # fmt: skip
        try:
            time.sleep(40)  # past the random steps: SAC updates run
            for k in args.clips:
                results.append(_result("while training", k, time_queries(args.task, args.queries, k, tmp)))
                print(json.dumps(results[-1]))
        finally:
            train.terminate()
            train.wait(60)
    summary = {
        "machine": machine_info(),
        "task": args.task,
        "gl": GL,
        "size": f"{s.clip_width}x{s.clip_height}",
        "stride": s.clip_stride,
        "frames_per_clip": len(range(0, 251, s.clip_stride)) + (250 % s.clip_stride != 0),
        "results": results,
    }
    print(json.dumps(summary))
    Path(args.out).write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
