"""Env steps per second of every method's loop (AILP, AIRL, PEBBLE, BC+PEBBLE, D-REX+PEBBLE,
SAC on the true reward) and of SB3's SAC, each against the limit that the machine's matrix
products and the simulator allow, measured in the same run (``bench/throughput_limit.py``).

    python bench/throughput.py --steps 3000 --repeats 3
    python bench/throughput.py --methods ailp pebble --no-sb3

The methods run at the default precision (``auto``: bfloat16 hidden-layer products
where the hardware has them); ``ailp_fp32`` is the AILP loop in float32 throughout (skip with
``--no-fp32``). The cells are timed in turn, ``--repeats`` times (ailp, sac, sb3, ailp, sac,
sb3, ...: the machine's speed drifts between phases), and each one's median and spread are
reported, the ratios from the medians. All run on button-press at the paper's settings (actor
and critics 3x256, batch 512, one update per environment step) after the same warm-up: 1000
uniform random steps, then ``--warmup`` training steps that are not timed.

The limit of a method: 1 / (its FLOPs per env step / the peak product rate + the simulator's
step time), where the FLOPs are counted over one episode of its own loop and the peak is that
of a (batch x hidden) @ (hidden x hidden) product in its precision. ``<method>_of_limit`` is
its rate over the limit of SAC's loop (``limit_steps_per_s``, the same yardstick for all), and
``<method>_of_own_limit`` over the limit of the work it does itself.

Beside it, ``<method>_of_products_limit``: its rate over what its own matrix products allow,
each replayed alone at the shape, layout and precision the loop ran it in, plus the simulator
(``products_limit`` in ``throughput_limit.py``). The first limit's gap to this one is the
products' shapes. And ``<method>_of_loop_products_limit``: its rate over what the same products
allow as they ran in the loop, on operands colder in cache than a replay's;
``<method>_loop_products_limit_of_own_limit`` is that bound over its first limit, the most of
that limit a loop reaches whose products run no faster than its own did. Its gap to the loop is
everything that is not a product. Writes ``bench/results/throughput.json``.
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
from machine import cpu_flags
from sb3_adapter import GymAdapter, paper_sac
from throughput_limit import LoopCount, count_flops, env_step_seconds, limit, product_rate, products_limit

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


def _config(method: Method, args: argparse.Namespace, precision: Precision, steps: int) -> RunConfig:
    return RunConfig(
        task=args.task,
        method=method,
        steps=steps,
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


def _counted_trainer(method: Method, args: argparse.Namespace, precision: Precision) -> LoopCount:
    """FLOPs per env step of the method's loop, over an episode after the warm-up, and the
    seconds per env step of its products, each alone and as they ran over the next episode."""
    trainer = build_trainer(_config(method, args, precision, args.warmup + 2000), None)
    return count_flops(trainer.train, args.warmup)


def _timed_trainer(method: Method, args: argparse.Namespace, precision: Precision) -> float:
    warmup = args.warmup
    trainer = build_trainer(_config(method, args, precision, warmup + args.steps), None)
    marks: list[tuple[float, int]] = []

    def on_progress(p: Progress) -> None:
        if p.phase == "learning" and p.learning_steps >= warmup:
            marks.append((time.perf_counter(), p.env_steps))

    trainer.train(on_progress)
    if len(marks) < 2:
        raise SystemExit(f"--steps {args.steps} ends before a whole episode is timed: give at least an episode")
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
    p.add_argument("--repeats", type=int, default=3, help="run the whole sequence this many times; medians")
    p.add_argument("--out", default="bench/results/throughput.json")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--no-fp32", action="store_true", help="skip the float32 variant of the AILP loop")
    p.add_argument("--no-sb3", action="store_true", help="skip stable-baselines3's SAC")
    p.add_argument("--methods", nargs="+", default=[m.value for m in Method], choices=[m.value for m in Method])
    p.add_argument("--note", default="", help="how the machine was (idle, or what ran beside), kept in the JSON")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    default_dtype = compute_dtype(Precision.AUTO, device)
    cells: dict[str, Any] = {
        m.value: (lambda m=m: _timed_trainer(m, args, Precision.AUTO)) for m in map(Method, args.methods)
    }
    if not (args.no_fp32 or default_dtype == torch.float32) and "ailp" in cells:
        cells["ailp_fp32"] = lambda: _timed_trainer(Method.AILP, args, Precision.FLOAT32)
    if not args.no_sb3:
        cells["sb3_sac"] = lambda: _timed_sb3(args.task, args.warmup, args.steps, args.device)
    # The limit first, on the same warm machine: the product rate in each precision, the
    # simulator alone, and each loop's own FLOPs.
    precisions = {name: torch.float32 if name == "ailp_fp32" else default_dtype for name in cells if name != "sb3_sac"}
    sac_cfg = SACConfig()
    shape = (sac_cfg.batch_size, sac_cfg.hidden_sizes[0], sac_cfg.hidden_sizes[0])
    peak = {dtype_name(d): product_rate(*shape, d) for d in {*precisions.values(), torch.float32}}
    env_seconds = env_step_seconds(args.task)
    counted = {
        name: _counted_trainer(
            Method.AILP if name == "ailp_fp32" else Method(name),
            args,
            Precision.FLOAT32 if name == "ailp_fp32" else Precision.AUTO,
        )
        for name in precisions
    }
    flops = {name: c.flops for name, c in counted.items()}
    product_seconds = {name: c.products_alone_seconds for name, c in counted.items()}
    in_loop_seconds = {name: c.products_in_loop_seconds for name, c in counted.items()}
    shapes_limit = {name: products_limit(product_seconds[name], env_seconds) for name in precisions}
    in_loop_limit = {name: products_limit(in_loop_seconds[name], env_seconds) for name in precisions}
    own_limit = {name: limit(flops[name], peak[dtype_name(d)], env_seconds) for name, d in precisions.items()}
    for name in precisions:
        print(
            f"{name:10s} {flops[name] / 1e9:6.2f} GFLOP per env step; limit {own_limit[name]:7.1f} env steps/s;"
            f" its products alone {product_seconds[name] * 1000:.2f} ms per env step, limit {shapes_limit[name]:7.1f};"
            f" in the loop {in_loop_seconds[name] * 1000:.2f} ms, limit {in_loop_limit[name]:7.1f}"
            f" ({in_loop_limit[name] / own_limit[name]:.2f} of the first)"
        )
    samples: dict[str, list[float]] = {name: [] for name in cells}
    for rep in range(args.repeats):
        for name, cell in cells.items():
            samples[name].append(cell())
            print(f"[{rep + 1}/{args.repeats}] {name:10s} {samples[name][-1]:7.1f} env steps/s", flush=True)
    results: dict[str, Any] = {name: float(np.median(v)) for name, v in samples.items()}
    results["samples"] = samples
    results["spread"] = {
        name: {"min": min(v), "max": max(v), "range_over_median": (max(v) - min(v)) / float(np.median(v))}
        for name, v in samples.items()
    }
    yardstick = own_limit.get("sac")
    results["limit"] = {
        "product_shape": list(shape),
        "peak_gflops": {k: v / 1e9 for k, v in peak.items()},
        "env_step_ms": env_seconds * 1000,
        "gflop_per_env_step": {k: v / 1e9 for k, v in flops.items()},
        "limit_steps_per_s": own_limit,
        "products_ms_per_env_step": {k: v * 1000 for k, v in product_seconds.items()},
        "products_limit_steps_per_s": shapes_limit,
        "products_in_loop_ms_per_env_step": {k: v * 1000 for k, v in in_loop_seconds.items()},
        "loop_products_limit_steps_per_s": in_loop_limit,
    }
    if yardstick is not None:
        results["limit_steps_per_s"] = yardstick
    for name in precisions:
        results[f"{name}_of_own_limit"] = results[name] / own_limit[name]
        results[f"{name}_of_products_limit"] = results[name] / shapes_limit[name]
        results[f"{name}_of_loop_products_limit"] = results[name] / in_loop_limit[name]
        # The most of its own limit that any loop reaches whose products run as this one's did.
        results[f"{name}_loop_products_limit_of_own_limit"] = in_loop_limit[name] / own_limit[name]
        if yardstick is not None:
            results[f"{name}_of_limit"] = results[name] / yardstick
    for name in list(cells):
        if name != "sac" and "sac" in results:
            results[f"{name}_over_sac"] = results[name] / results["sac"]
        if name != "sb3_sac" and "sb3_sac" in results:
            results[f"{name}_over_sb3_sac"] = results[name] / results["sb3_sac"]
    results["settings"] = {
        "task": args.task,
        "steps": args.steps,
        "warmup": args.warmup,
        "threads": args.threads,
        "device": args.device,
        "repeats": args.repeats,
        "default_precision": dtype_name(default_dtype),
        "cpu": platform.processor() or platform.machine(),
        "cpu_flags": cpu_flags(),
        "torch": torch.__version__,
        "note": args.note,
    }
    print(f"default products in {results['settings']['default_precision']}; {results['settings']['cpu_flags']}")
    for k, v in results.items():
        if "_over_" in k or k.endswith("_limit"):
            print(f"{k:28s} {v:.3f}")
    for name, sp in results["spread"].items():
        print(f"{name:10s} median {results[name]:7.1f}, range {sp['min']:.1f}-{sp['max']:.1f} env steps/s")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
