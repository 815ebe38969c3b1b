"""Seconds for `ailp pretrain` (1,000 random + 9,000 state-entropy steps at the paper's settings)
to warm one seed's cache, from one or more checkouts, interleaved (A, B, A, B, ...) because this
machine's speed drifts over half an hour.

    git worktree add /tmp/old <ref>
    python bench/pretrain_time.py --checkout new=. --checkout old=/tmp/old --repeats 2 --threads 2

Each repeat runs the checkout's own ``backend.cli pretrain`` in a fresh process with an empty
DATA_DIR (so nothing is cached), with this checkout's Python. Prints the seconds and appends a
JSON entry, with the CPU flags, to ``bench/results/pretrain_time.json``.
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from results_log import append_entry  # noqa: E402

from backend.machine import machine_info  # noqa: E402


def _checkout(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not (Path(path) / "backend" / "cli.py").is_file():
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=PATH to a checkout of this project")
    return name, Path(path).resolve()


def time_once(checkout: Path, task: str, seed: int, threads: int) -> float:
    with tempfile.TemporaryDirectory() as data:
        env = {**os.environ, "PYTHONPATH": str(checkout), "DATA_DIR": data, "WORKER_THREADS": str(threads),
               "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}  # fmt: skip
        cmd = [sys.executable, "-m", "backend.cli", "pretrain", "--task", task, "--seed", str(seed), "--quiet"]
        out = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True, check=False)
        if out.returncode != 0:
            raise SystemExit(f"{checkout}: ailp pretrain failed:\n{out.stderr[-2000:]}")
        return float(json.loads(out.stdout.splitlines()[-1])["seconds"])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkout", type=_checkout, action="append", required=True, help="NAME=PATH, repeatable")
    p.add_argument("--task", default="button-press")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, choices=(1, 2), help="torch threads (WORKER_THREADS)")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", type=Path, default=ROOT / "bench/results/pretrain_time.json")
    args = p.parse_args()
    if args.repeats < 1:
        p.error("--repeats: at least 1")
    seconds: dict[str, list[float]] = {name: [] for name, _ in args.checkout}
    for r in range(args.repeats):
        for name, path in args.checkout:
            s = time_once(path, args.task, args.seed, args.threads)
            seconds[name].append(s)
            print(f"repeat {r + 1}: {name:10s} {s:7.1f} s", flush=True)
    for name, values in seconds.items():
        print(f"{name:10s} median {statistics.median(values):7.1f} s over {len(values)}")
    entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "task": args.task, "seed": args.seed,
             "threads": args.threads, "machine": machine_info(), "seconds": seconds,
             "checkouts": {name: str(path) for name, path in args.checkout}}  # fmt: skip
    append_entry(args.out, entry)
    print(f"appended to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
