"""Learning curves of SAC on the true reward: our SAC (float32 and bfloat16 hidden-layer
products) against stable-baselines3's SAC at the same settings, on one Meta-World task, one
cell per call.

    python bench/learning_comparison.py --impl ours_fp32 --seed 0 --steps 20000
    python bench/learning_comparison.py --impl ours_bf16 --seed 0 --steps 20000
    python bench/learning_comparison.py --impl sb3 --seed 0 --steps 20000
    python bench/learning_comparison.py --summary

Each call appends one JSON line (curve of eval success / return every ``--eval-interval``
steps, 10 deterministic episodes on the same evaluation seeds) to
``bench/results/learning_comparison.jsonl``; ``--summary`` prints the mean curve per impl.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from backend.compose import build_trainer
from backend.demos import expert_mean_return
from backend.envs import make_env
from backend.learner.config import EvalConfig, Method, Precision, PretrainConfig, RunConfig, SACConfig
from backend.learner.evaluation import evaluate
from backend.learner.metrics import read_metrics

RESULTS = Path("bench/results/learning_comparison.jsonl")
RANDOM_STEPS = 1000
IMPLS = {"ours_fp32": Precision.FLOAT32, "ours_bf16": Precision.BFLOAT16, "sb3": None}


def run_ours(
    task: str, seed: int, steps: int, eval_interval: int, precision: Precision, threads: int
) -> list[dict[str, Any]]:
    run_dir = Path("runs/bench-compare") / f"{task}-{precision.value}-s{seed}"
    cfg = RunConfig(
        task=task,
        method=Method.SAC,
        seed=seed,
        steps=steps,
        threads=threads,
        checkpoint_interval=10**9,
        pretrain=PretrainConfig(random_steps=RANDOM_STEPS, entropy_steps=0, cache=False),
        eval=EvalConfig(interval=eval_interval, episodes=10),
        sac=SACConfig(precision=precision),
    )
    if (run_dir / "metrics.jsonl").exists():
        (run_dir / "metrics.jsonl").unlink()
    build_trainer(cfg, run_dir).train()
    return [
        {"step": r["step"], "success": r["eval/success"], "return": r["eval/return"]}
        for r in read_metrics(run_dir / "metrics.jsonl")
        if "eval/success" in r
    ]


def run_sb3(task: str, seed: int, steps: int, eval_interval: int, threads: int) -> list[dict[str, Any]]:
    from sb3_adapter import GymAdapter, paper_sac
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(threads)
    env = GymAdapter(make_env(task, seed=seed))
    eval_env = make_env(task, seed=10_000 + seed)
    model = paper_sac(env, RANDOM_STEPS, seed, "cpu")
    curve: list[dict[str, Any]] = []

    def do_eval(step: int) -> None:
        m, _ = evaluate(eval_env, lambda o: model.predict(o, deterministic=True)[0], 10, None)
        curve.append({"step": step, "success": m["eval/success"], "return": m["eval/return"]})

    class Evaluator(BaseCallback):  # type: ignore[misc]
        def _on_step(self) -> bool:
            learned = self.num_timesteps - RANDOM_STEPS
            if learned >= 0 and learned % eval_interval == 0:
                do_eval(learned)
            return True

    model.learn(total_timesteps=RANDOM_STEPS + steps, callback=Evaluator())
    return curve


def summary(task: str) -> None:
    """Mean curves per implementation, and per-seed figures: the mean of the last two
    evaluations' success and return (one evaluation is noisy: 10 episodes of a binary
    success). Also written to ``learning_comparison_summary.json``."""
    by_impl: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for line in RESULTS.read_text().splitlines():
        r = json.loads(line)
        if r["task"] == task:
            by_impl[r["impl"]].append(r)
    out: dict[str, Any] = {"task": task, "impls": {}}
    for impl, runs in sorted(by_impl.items()):
        runs.sort(key=lambda r: r["seed"])
        steps = sorted({p["step"] for r in runs for p in r["curve"]})
        curve = []
        for s in steps:
            pts = [p for r in runs for p in r["curve"] if p["step"] == s]
            curve.append(
                {
                    "step": s,
                    "success": float(np.mean([p["success"] for p in pts])),
                    "return": float(np.mean([p["return"] for p in pts])),
                    "n": len(pts),
                }
            )
        late = [
            {
                "seed": r["seed"],
                "success": float(np.mean([p["success"] for p in r["curve"][-2:]])),
                "return": float(np.mean([p["return"] for p in r["curve"][-2:]])),
            }
            for r in runs
        ]
        rate = float(np.mean([r["steps_per_second"] for r in runs]))
        out["impls"][impl] = {
            "seeds": [r["seed"] for r in runs],
            "steps_per_second": rate,
            "curve": curve,
            "last_two_evals_per_seed": late,
            "last_two_evals_success_mean": float(np.mean([x["success"] for x in late])),
            "last_two_evals_success_std": float(np.std([x["success"] for x in late])),
            "last_two_evals_return_mean": float(np.mean([x["return"] for x in late])),
            "last_two_evals_return_std": float(np.std([x["return"] for x in late])),
        }
        print(f"{impl}: seeds {[r['seed'] for r in runs]}, env steps/s {rate:.1f} (incl. evaluations)")
        for c in curve:
            print(f"  step {c['step']:6d}  success {c['success']:.2f}  return {c['return']:7.1f}  (n={c['n']})")
        per_seed = "  ".join(f"s{x['seed']} {x['success']:.2f}/{x['return']:.0f}" for x in late)
        print(f"  last two evals, success/return per seed: {per_seed}")
        o = out["impls"][impl]
        print(
            f"  last two evals, mean over seeds: success {o['last_two_evals_success_mean']:.2f}"
            f" +- {o['last_two_evals_success_std']:.2f}, return {o['last_two_evals_return_mean']:.0f}"
            f" +- {o['last_two_evals_return_std']:.0f}"
        )
    path = RESULTS.with_name("learning_comparison_summary.json")
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--impl", choices=sorted(IMPLS))
    p.add_argument("--task", default="button-press")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--eval-interval", type=int, default=5000)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--summary", action="store_true")
    args = p.parse_args()
    if args.summary:
        summary(args.task)
        return
    if args.impl is None:
        p.error("--impl is required (or --summary)")
    t0 = time.perf_counter()
    precision = IMPLS[args.impl]
    if precision is None:
        curve = run_sb3(args.task, args.seed, args.steps, args.eval_interval, args.threads)
    else:
        curve = run_ours(args.task, args.seed, args.steps, args.eval_interval, precision, args.threads)
    wall = time.perf_counter() - t0
    rec = {
        "impl": args.impl,
        "task": args.task,
        "seed": args.seed,
        "steps": args.steps,
        "threads": args.threads,
        "wall_seconds": wall,
        "steps_per_second": (args.steps + RANDOM_STEPS) / wall,
        "expert_mean_return": expert_mean_return(args.task),
        "curve": curve,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with RESULTS.open("a") as f:
        f.write(json.dumps(rec) + "\n")
    for pt in curve:
        print(f"step {pt['step']:6d}  success {pt['success']:.2f}  return {pt['return']:.1f}")
    print(f"{args.impl} seed {args.seed}: {wall:.0f} s; appended to {RESULTS}")


if __name__ == "__main__":
    main()
