"""Render the preview image of each task shown by the UI's create-run form (frontend/public/tasks/)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.render.gl import choose_gl_backend  # noqa: E402

choose_gl_backend("auto")

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from backend.envs import make_env  # noqa: E402
from backend.envs.metaworld_env import METAWORLD_TASKS  # noqa: E402
from backend.learner.rollout import rollout  # noqa: E402
from backend.render import make_frame_renderer  # noqa: E402


def main() -> None:
    out = ROOT / "frontend" / "public" / "tasks"
    out.mkdir(parents=True, exist_ok=True)
    for task in (*METAWORLD_TASKS, "point-reach"):
        env = make_env(task, 0)
        expert = env.scripted_expert()
        act_dim = env.act_dim
        traj = rollout(env, expert.act if expert else (lambda o, n=act_dim: np.zeros(n)))
        env.close()
        with make_frame_renderer(task, 320, 240, fast=False) as r:
            frames = list(r.frames(traj, 50))
        Image.fromarray(frames[len(frames) // 2]).resize((160, 120), Image.LANCZOS).save(out / f"{task}.png")
        print(task)


if __name__ == "__main__":
    main()
