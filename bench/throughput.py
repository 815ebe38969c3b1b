"""Env steps per second of the AILP loop, of our SAC on the true reward, and of SB3's SAC.

    python bench/throughput.py --steps 3000 --repeats 2

``ailp`` and ``sac`` run at the default precision (``auto``: bfloat16 hidden-layer products
where the hardware has them); ``ailp_fp32`` is the AILP loop in float32 throughout (skip with
``--no-fp32``). Each cell is timed ``--repeats`` times in turn (the machine's speed drifts
between phases) and the median is reported. All run on button-press at the paper's settings
(actor and critics 3x256, batch 512, one update per environment step) after the same warm-up:
1000 uniform random steps, then ``--warmup`` training steps that are not timed. Writes
``bench/results/throughput.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_adapter import GymAdapter, paper_sac

from backend.compose import build_trainer
from backend.envs import make_env
from backend.learner.config import (
    EvalConfig,
    FeedbackConfig,
    Method,
    Precision,
    PretrainConfig,
    RunConfig,
    SACConfig,
)
from backend.learner.precision import compute_dtype, dtype_name
from backend.learner.trainer import Progress

RANDOM_STEPS = 1000


def _timed_trainer(method: Method, args: argparse.Namespace, precision: Precision) -> float:
    warmup = args.warmup
    cfg = RunConfig(
        task=args.task,
        method=method,
        steps=warmup + args.steps,
        demos=1,
        device=args.device,
        threads=args.threads,
        data_dir=args.data_dir,
        checkpoint_interval=10**9,
        pretrain=PretrainConfig(random_steps=RANDOM_STEPS, entropy_steps=0, cache=False),
        eval=EvalConfig(interval=10**9, episodes=0),
        feedback=FeedbackConfig(),  # 20 queries every 5000 steps, the first at the start
        sac=SACConfig(precision=precision),
    )
    trainer = build_trainer(cfg, None)
    marks: list[tuple[float, int]] = []

    def on_progress(p: Progress) -> None:
        if p.phase == "learning" and p.learning_steps >= warmup:
            marks.append((time.perf_counter(), p.env_steps))

    trainer.train(on_progress)
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    return (s1 - s0) / (t1 - t0)


def _timed_sb3(task: str, warmup: int, steps: int, device: str) -> float:
    from stable_baselines3.common.callbacks import BaseCallback

    env = GymAdapter(make_env(task, seed=0))
    model = paper_sac(env, RANDOM_STEPS, 0, device)
    marks: list[tuple[float, int]] = []

    class Clock(BaseCallback):  # type: ignore[misc]
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n == RANDOM_STEPS + warmup or n == RANDOM_STEPS + warmup + steps:
                marks.append((time.perf_counter(), n))
            return True

    model.learn(total_timesteps=RANDOM_STEPS + warmup + steps, callback=Clock())
    (t0, s0), (t1, s1) = marks
    return (s1 - s0) / (t1 - t0)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=3000, help="timed environment steps per method")
    p.add_argument("--warmup", type=int, default=500, help="untimed training steps after the random ones")
    p.add_argument("--task", default="button-press")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu")
    p.add_argument("--repeats", type=int, default=1, help="run the whole sequence this many times; medians")
    p.add_argument("--out", default="bench/results/throughput.json")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--no-fp32", action="store_true", help="skip the float32 variant of the AILP loop")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    default_dtype = compute_dtype(Precision.AUTO, device)
    cells: dict[str, Any] = {
        "ailp": lambda: _timed_trainer(Method.AILP, args, Precision.AUTO),
        "ailp_fp32": lambda: _timed_trainer(Method.AILP, args, Precision.FLOAT32),
        "sac": lambda: _timed_trainer(Method.SAC, args, Precision.AUTO),
        "sb3_sac": lambda: _timed_sb3(args.task, args.warmup, args.steps, args.device),
    }
    if args.no_fp32 or default_dtype == torch.float32:
        del cells["ailp_fp32"]
    samples: dict[str, list[float]] = {name: [] for name in cells}
    for rep in range(args.repeats):
        for name, cell in cells.items():
            samples[name].append(cell())
            print(f"[{rep + 1}/{args.repeats}] {name:10s} {samples[name][-1]:7.1f} env steps/s", flush=True)
    results: dict[str, Any] = {name: float(np.median(v)) for name, v in samples.items()}
    results["samples"] = samples
    results["ailp_over_sac"] = results["ailp"] / results["sac"]
    results["ailp_over_sb3_sac"] = results["ailp"] / results["sb3_sac"]
    if "ailp_fp32" in results:
        results["ailp_fp32_over_sb3_sac"] = results["ailp_fp32"] / results["sb3_sac"]
    results["settings"] = {
        "task": args.task,
        "steps": args.steps,
        "warmup": args.warmup,
        "threads": args.threads,
        "device": args.device,
        "repeats": args.repeats,
        "default_precision": dtype_name(default_dtype),
        "cpu": platform.processor() or platform.machine(),
        "torch": torch.__version__,
    }
    print(f"default products in {results['settings']['default_precision']}")
    print(f"ailp/sac {results['ailp_over_sac']:.3f}   ailp/sb3_sac {results['ailp_over_sb3_sac']:.3f}")
    if "ailp_fp32" in results:
        print(f"ailp_fp32/sb3_sac {results['ailp_fp32_over_sb3_sac']:.3f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
