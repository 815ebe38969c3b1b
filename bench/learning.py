"""Run one learning cell (task, method, demos, seed, steps) and append its result.

    python bench/learning.py --task button-press --method ailp --demos 1 --seed 0 --steps 40000

Appends one JSON line to ``bench/results/learning.jsonl`` with the whole evaluation curve
(success rate and normalised return against learning steps), so curves over several seeds
and methods build up across runs. ``--summary`` prints the mean curve per cell instead.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from machine import cpu_flags

from backend.compose import build_trainer
from backend.learner.config import (
    DemoKind,
    EvalConfig,
    Method,
    RunConfig,
    from_dict,
    load_config_file,
    merge_config,
    to_dict,
)
from backend.learner.metrics import read_metrics

RESULTS = Path("bench/results/learning.jsonl")


def run_cell(args: argparse.Namespace) -> dict[str, Any]:
    base = to_dict(RunConfig())
    if args.config:
        base = merge_config(base, load_config_file(Path(args.config)))
    cfg = from_dict(RunConfig, base)
    cfg = replace(
        cfg,
        task=args.task,
        method=Method(args.method),
        demos=args.demos,
        demo_kind=DemoKind(args.demo_kind),
        seed=args.seed,
        steps=args.steps,
        eval=EvalConfig(interval=args.eval_interval, episodes=10),
    )
    run_dir = Path(args.run_root) / f"{cfg.task}-{cfg.method.value}-d{cfg.demos}{cfg.demo_kind.value[0]}-s{cfg.seed}"
    t0 = time.perf_counter()
    trainer = build_trainer(cfg, run_dir)
    trainer.train()
    wall = time.perf_counter() - t0
    curve = [
        {k: r.get(k) for k in ("step", "eval/success", "eval/normalized_return", "eval/return")}
        for r in read_metrics(run_dir / "metrics.jsonl")
        if "eval/success" in r
    ]
    return {
        "task": cfg.task,
        "method": cfg.method.value,
        "demos": cfg.demos,
        "demo_kind": cfg.demo_kind.value,
        "seed": cfg.seed,
        "steps": cfg.steps,
        "wall_seconds": wall,
        "labels": trainer.progress().labels,
        "cpu_flags": cpu_flags(),
        "curve": curve,
        "config": to_dict(cfg),
    }


def summary(results: Path) -> None:
    cells: dict[tuple[Any, ...], list[dict[str, Any]]] = defaultdict(list)
    for line in results.read_text().splitlines():
        r = json.loads(line)
        cells[(r["task"], r["method"], r["demos"], r["demo_kind"])].append(r)
    for key, runs in sorted(cells.items()):
        steps = sorted({p["step"] for r in runs for p in r["curve"]})
        print(f"{key}: {len(runs)} seed(s)")
        for s in steps:
            vals = [p["eval/success"] for r in runs for p in r["curve"] if p["step"] == s]
            print(f"  step {s:7d}  success {np.mean(vals):.2f}  (n={len(vals)})")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="button-press")
    p.add_argument("--method", default="ailp", choices=[m.value for m in Method])
    p.add_argument("--demos", type=int, default=1)
    p.add_argument("--demo-kind", default="expert", choices=[k.value for k in DemoKind])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--eval-interval", type=int, default=5000)
    p.add_argument("--config", help="TOML/JSON RunConfig overrides")
    p.add_argument("--run-root", default="runs/bench")
    p.add_argument("--summary", action="store_true")
    p.add_argument("--results", type=Path, default=RESULTS, help="the JSON-lines file to append to (or summarise)")
    args = p.parse_args()
    if args.summary:
        summary(args.results)
        return
    result = run_cell(args)
    args.results.parent.mkdir(parents=True, exist_ok=True)
    with args.results.open("a") as f:
        f.write(json.dumps(result) + "\n")
    for pt in result["curve"]:
        print(f"step {pt['step']:7d}  success {pt['eval/success']:.2f}  normalized {pt['eval/normalized_return']}")
    print(f"appended to {args.results} ({result['wall_seconds']:.0f} s)")


if __name__ == "__main__":
    main()
