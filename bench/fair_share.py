"""How a worker shares the CPU: its training speed beside an unrelated busy process, and the
time to render a pair beside its training, with the old coordination (training at niceness 10)
and the new one (niceness 0; training gives RENDER_YIELD_SHARE of its time to the renderer while
pairs wait for clips).

    .venv/bin/python bench/fair_share.py --seconds 60 --pairs 4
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BURN = "while True: pass"


def child_train(task: str, seconds: float, share: float, out: str, threads: int = 2) -> None:
    """Train ``task`` for ``seconds`` past its random steps; print env steps/s over that time."""
    import threading
    from dataclasses import replace

    from backend.compose import build_trainer
    from backend.learner.config import PretrainConfig, RunConfig

    pre = PretrainConfig(random_steps=300, entropy_steps=10**7, cache=False)
    cfg = replace(RunConfig(task=task, demos=0, pretrain=pre, data_dir=out, threads=threads), steps=10**7)
    trainer = build_trainer(cfg, None)
    trainer.yield_share = share
    result: dict[str, float] = {}

    def measure() -> None:
        # From the end of the random steps (SAC updates run), by the clock, not at episode ends:
        # a starved loop may not finish an episode in the whole window.
        while trainer.env_steps <= 300:
            time.sleep(0.05)
        t0, s0 = time.perf_counter(), trainer.env_steps
        time.sleep(seconds)
        result["steps_per_second"] = round((trainer.env_steps - s0) / (time.perf_counter() - t0), 2)
        trainer.interrupt_requested = True

    thread = threading.Thread(target=measure, daemon=True)
    thread.start()
    trainer.train()
    thread.join()
    trainer.close()
    print(json.dumps(result), flush=True)


def train(task: str, seconds: float, niceness: int, share: float, tmp: Path, threads: int = 2) -> subprocess.Popen[str]:
    cmd = [sys.executable, __file__, "--child-train", "--task", task, "--seconds", str(seconds),
           "--share", str(share), "--out", str(tmp), "--threads", str(threads)]  # fmt: skip
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True,
                            preexec_fn=(lambda: os.nice(niceness)) if niceness else None)  # fmt: skip


def speed_beside_busy(
    task: str, seconds: float, niceness: int, share: float, tmp: Path, threads: int = 2, busy: int | None = None
) -> float:
    """Training speed beside ``busy`` burning processes (default: one per core)."""
    n = (os.cpu_count() or 2) if busy is None else busy
    burners = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(n)]
    try:
        proc = train(task, seconds, niceness, share, tmp, threads)
        out, _ = proc.communicate(timeout=seconds * 20 + 600)
    finally:
        for b in burners:
            b.kill()
            b.wait()
    return float(json.loads(out.strip().splitlines()[-1])["steps_per_second"])


def render_beside_training(task: str, pairs: int, niceness: int, share: float, tmp: Path) -> list[float]:
    sys.path.insert(0, str(ROOT / "bench"))
    from render import time_pairs  # bench/render.py: the same pairs, settings and timing

    proc = train(task, 3600, niceness, share, tmp)
    try:
        time.sleep(40)  # past the random steps: SAC updates run
        return time_pairs(task, pairs, tmp)
    finally:
        proc.kill()
        proc.wait()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="button-press")
    p.add_argument("--seconds", type=float, default=60.0, help="training time measured per condition")
    p.add_argument("--pairs", type=int, default=4)
    p.add_argument("--share", type=float, default=0.5, help="RENDER_YIELD_SHARE of the new coordination")
    p.add_argument("--child-train", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--threads", type=int, default=2, help=argparse.SUPPRESS)
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "fair_share.json"))
    args = p.parse_args()
    if args.child_train:
        child_train(args.task, args.seconds, args.share, args.out, args.threads)
        return
    from backend.machine import machine_info
    from backend.render.gl import choose_gl_backend

    os.environ.setdefault("MUJOCO_GL", choose_gl_backend("auto"))
    import numpy as np

    conditions = {"niceness 10 (before)": (10, 0.0), "niceness 0, renderer yield (now)": (0, args.share)}
    results = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for name, (nice, share) in conditions.items():
            sps = speed_beside_busy(args.task, args.seconds, nice, 0.0, tmp)
            pair = render_beside_training(args.task, args.pairs, nice, share, tmp)
            results.append({"condition": name, "train_steps_per_second_beside_busy_process": sps,
                            "pair_seconds_beside_training": [round(t, 3) for t in pair],
                            "median_pair_seconds": round(float(np.median(pair)), 3)})  # fmt: skip
            print(json.dumps(results[-1]), flush=True)
    summary = {"task": args.task, "seconds": args.seconds, "machine": machine_info(), "results": results}
    Path(args.out).write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
