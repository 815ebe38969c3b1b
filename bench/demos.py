"""Measure the expert and imperfect demonstrators: mean return and success over N rollouts.

    python bench/demos.py --episodes 100

Prints a table, writes ``bench/results/demos.json`` and the per-task figures the learner uses
for normalisation (``backend/demos/stats.json``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from backend.demos import generate_demos
from backend.demos.stats import STATS_PATH
from backend.envs import TOY_TASKS
from backend.envs.metaworld_env import METAWORLD_TASKS
from backend.learner.config import DemoKind

PAPER_TABLE_1 = {
    "button-press": (1773.0, 614.7),
    "door-open": (2015.9, 769.9),
    "window-open": (1982.9, 681.3),
    "door-close": (2024.0, 1166.4),
    "drawer-close": (2032.2, 1473.0),
    "window-close": (2032.2, 395.5),
}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--tasks", nargs="*", default=[*METAWORLD_TASKS, *TOY_TASKS])
    p.add_argument("--out", default="bench/results/demos.json")
    args = p.parse_args()
    results: dict[str, dict[str, dict[str, float]]] = {}
    for task in args.tasks:
        results[task] = {}
        for kind in DemoKind:
            t0 = time.perf_counter()
            demos = generate_demos(task, kind, args.episodes, seed=2024)
            rets = np.array([d.true_return for d in demos])
            results[task][kind.value] = {
                "mean_return": float(rets.mean()),
                "std_return": float(rets.std()),
                "success_rate": float(np.mean([d.success for d in demos])),
                "episodes": args.episodes,
            }
            r = results[task][kind.value]
            paper = PAPER_TABLE_1.get(task)
            ref = f"  (paper {paper[0 if kind is DemoKind.EXPERT else 1]})" if paper else ""
            print(
                f"{task:14s} {kind.value:9s} return {r['mean_return']:8.1f} +- {r['std_return']:6.1f}"
                f"  success {r['success_rate']:.2f}{ref}  [{time.perf_counter() - t0:.1f}s]",
                flush=True,
            )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    merged = json.loads(STATS_PATH.read_text()) if STATS_PATH.is_file() else {}
    merged.update(results)
    STATS_PATH.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
    print(f"wrote {args.out} and {STATS_PATH}")


if __name__ == "__main__":
    main()
