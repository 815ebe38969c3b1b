"""Env steps per second of the AILP loop, of our SAC on the true reward, and of SB3's SAC.

    python bench/throughput.py --steps 3000

Also the AILP loop with bfloat16 matrix products (``ailp_bf16``; skip with ``--no-bf16``).
All run on button-press at the paper's settings (actor and critics 3x256, batch 512,
one update per environment step) after the same warm-up: 1000 uniform random steps, then
``--warmup`` training steps that are not timed. Writes ``bench/results/throughput.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch
from sb3_adapter import GymAdapter, paper_sac

from backend.compose import build_trainer
from backend.envs import make_env
from backend.learner.config import EvalConfig, FeedbackConfig, Method, PretrainConfig, RunConfig, SACConfig
from backend.learner.trainer import Progress

RANDOM_STEPS = 1000


def _timed_trainer(
    method: Method, task: str, warmup: int, steps: int, data_dir: str, device: str, bf16: bool = False
) -> float:
    cfg = RunConfig(
        task=task,
        method=method,
        steps=warmup + steps,
        demos=1,
        device=device,
        data_dir=data_dir,
        checkpoint_interval=10**9,
        pretrain=PretrainConfig(random_steps=RANDOM_STEPS, entropy_steps=0, cache=False),
        eval=EvalConfig(interval=10**9, episodes=0),
        feedback=FeedbackConfig(),  # 20 queries every 5000 steps, the first at the start
        sac=SACConfig(bf16=bf16),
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
    p.add_argument("--out", default="bench/results/throughput.json")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--no-bf16", action="store_true", help="skip the bfloat16 variant of the AILP loop")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    results: dict[str, Any] = {}
    results["ailp"] = _timed_trainer(Method.AILP, args.task, args.warmup, args.steps, args.data_dir, args.device)
    print(f"ailp     {results['ailp']:7.1f} env steps/s", flush=True)
    if not args.no_bf16:
        results["ailp_bf16"] = _timed_trainer(
            Method.AILP, args.task, args.warmup, args.steps, args.data_dir, args.device, bf16=True
        )
        print(f"ailp_bf16 {results['ailp_bf16']:6.1f} env steps/s", flush=True)
    results["sac"] = _timed_trainer(Method.SAC, args.task, args.warmup, args.steps, args.data_dir, args.device)
    print(f"sac      {results['sac']:7.1f} env steps/s", flush=True)
    results["sb3_sac"] = _timed_sb3(args.task, args.warmup, args.steps, args.device)
    print(f"sb3_sac  {results['sb3_sac']:7.1f} env steps/s", flush=True)
    results["ailp_over_sac"] = results["ailp"] / results["sac"]
    results["ailp_over_sb3_sac"] = results["ailp"] / results["sb3_sac"]
    if "ailp_bf16" in results:
        results["ailp_bf16_over_sb3_sac"] = results["ailp_bf16"] / results["sb3_sac"]
    results["settings"] = {
        "task": args.task,
        "steps": args.steps,
        "warmup": args.warmup,
        "threads": args.threads,
        "device": args.device,
        "torch": torch.__version__,
    }
    print(f"ailp/sac {results['ailp_over_sac']:.3f}   ailp/sb3_sac {results['ailp_over_sb3_sac']:.3f}")
    if "ailp_bf16" in results:
        print(f"ailp_bf16/sb3_sac {results['ailp_bf16_over_sb3_sac']:.3f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
