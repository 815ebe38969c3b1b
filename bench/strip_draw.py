"""The label page's strips, drawn in a real Chromium: what each redraw costs, and what it does to
the page's frame rate.

Starts a real ``ailp serve`` (no workers) on SQLite with two runs of one rendered point-reach
pair each: one whose pair carries the learner's explanation (a strip over each clip, redrawn on
every frame of the shared clock) and one whose pair does not. ``frontend/e2e/strip_draw.mjs``
plays each pair for --play-ms and records every redraw's duration (the page's
``ailp:strip-draw`` user-timing measure) and the intervals between animation frames.

    .venv/bin/python bench/strip_draw.py               # writes bench/results/strip_draw.json

The API side of the strip (p50/p99 of /api/queries/next with and without it) is
``bench/api_latency.py --explanation off on``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.learner.explanation import MAX_POINTS  # noqa: E402
from bench.machine import machine_info  # noqa: E402
from storage.artifacts import ArtifactStore  # noqa: E402
from storage.db import make_engine, make_sessionmaker, migrate, transaction  # noqa: E402
from storage.models import Role  # noqa: E402
from tests import factories as f  # noqa: E402
from tests.processes import free_port, wait_healthy  # noqa: E402

ADMIN = "ailp_bench-admin"
FRONTEND = ROOT / "frontend"


def _clip(out: Path) -> int:
    """A point-reach clip at the service's own clip settings; returns the trajectory's length."""
    from backend.render.clips import ClipSettings, render_clip
    from backend.render.frames import make_frame_renderer

    settings = ClipSettings()
    traj = f.point_reach_trajectory(0)
    with make_frame_renderer("point-reach", settings.width, settings.height) as r:
        render_clip(r, traj, out, settings)
    return len(traj)


def _fill(url: str, artifacts: ArtifactStore, clip: Path, steps: int) -> tuple[dict[str, int], str]:
    # ``steps`` rewards per clip: the strip's cost is in its points, not in the video under it.
    """Two runs of one ready pair each, the first one's pair explaining itself; and the token of
    their admin (who sees every explanation)."""
    from backend.learner.explanation import QueryExplanation, explanation_to_json

    engine = make_engine(url)
    migrate(engine)
    factory = make_sessionmaker(engine)
    rng = np.random.default_rng(0)
    runs = {}
    with transaction(factory) as s:
        admin, token = f.user(s, Role.ADMIN, "admin")
        for name in ("with", "without"):
            run = f.run(s, admin)
            q = f.query(s, artifacts, run, 0, clip=clip)
            if name == "with":
                rewards = tuple(tuple(float(v) for v in rng.normal(size=steps)) for _ in range(2))
                spread = tuple(tuple(float(v) for v in np.abs(rng.normal(0.2, 0.05, size=steps))) for _ in range(2))
                q.explanation = explanation_to_json(
                    QueryExplanation(rewards, spread, 0.62, (0, 1), "disagreement", 0.3)
                )
            runs[name] = run.id
    engine.dispose()
    return runs, token


def _summary(durations: list[float]) -> dict[str, float | int]:
    a = np.asarray(durations, dtype=np.float64)
    if not len(a):
        return {"n": 0}

    def ms(x: float) -> float:
        return round(float(x), 3)

    return {"n": len(a), "p50_ms": ms(np.percentile(a, 50)), "p99_ms": ms(np.percentile(a, 99)),
            "max_ms": ms(a.max()), "mean_ms": ms(a.mean())}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--play-ms", type=int, default=10_000, help="how long each page plays its pair")
    p.add_argument(
        "--points",
        type=int,
        default=MAX_POINTS,
        help="rewards per clip in the strip (the learner keeps at most this many: a Meta-World episode)",
    )
    p.add_argument("--out", type=Path, default=ROOT / "bench/results/strip_draw.json")
    args = p.parse_args()
    if args.play_ms < 1000:
        p.error("--play-ms must be at least 1000")
    if not 1 <= args.points <= MAX_POINTS:
        p.error(f"--points must be in [1, {MAX_POINTS}]")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        url = f"sqlite:///{tmp / 'ailp.db'}"
        artifacts = ArtifactStore(tmp / "art")
        clip = tmp / "clip.mp4"
        clip_steps = _clip(clip)
        runs, token = _fill(url, artifacts, clip, args.points)
        port = free_port()
        env = {**os.environ, "DATABASE_URL": url, "ARTIFACT_DIR": str(tmp / "art"), "DATA_DIR": str(tmp / "data"),
               "ADMIN_TOKEN": ADMIN, "PORT": str(port), "WORKERS": "0"}  # fmt: skip
        log = (tmp / "serve.log").open("wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "serve"], env=env, stdout=log, stderr=log, cwd=ROOT
        )
        base = f"http://127.0.0.1:{port}"
        try:
            wait_healthy(base)
            out = tmp / "e2e"
            run = subprocess.run(
                ["node", "e2e/strip_draw.mjs"], cwd=FRONTEND, capture_output=True, text=True, timeout=300,
                env={**os.environ, "BASE_URL": base, "ADMIN_TOKEN": token, "OUT_DIR": str(out),
                     "RUNS": ",".join(f"{k}:{v}" for k, v in runs.items()), "PLAY_MS": str(args.play_ms)},
            )  # fmt: skip
            if run.returncode != 0:
                sys.exit(f"strip_draw.mjs failed:\n{run.stdout}\n{run.stderr}")
            shown = json.loads((out / "result.json").read_text())
        finally:
            proc.terminate()
            proc.wait(30)
            log.close()
    pages: dict[str, Any] = {}
    for name, page in shown["pages"].items():
        frames = page["frames"][1:]  # the first interval is from the page's last call to the first frame
        pages[name] = {"strips": page["strips"], "videos_playing": page["playing"], "redraw": _summary(page["draws"]),
                       "frame_interval": _summary(frames)}  # fmt: skip
        print(
            f"{name:8} strips {page['strips']}  redraws {pages[name]['redraw']}  frames {pages[name]['frame_interval']}"
        )
    result = {"machine": machine_info(), "points_per_strip": args.points, "clip_steps": clip_steps,
              "play_ms": args.play_ms, "pages": pages,
              "command": " ".join(["bench/strip_draw.py", *sys.argv[1:]])}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
