"""Where one environment step of a method's loop spends its time, in two passes over the real
loop after a warm-up.

    python bench/profile_step.py --methods sac ailp pebble --threads 1 2 --steps 500 --no-operators

1. Phases, by wall clock (no profiler), in ms per env step: the simulator's step, acting, replay
   sampling, the learning reward of the sampled batch (``-phi`` for AILP, the ensemble for the
   PEBBLE family, the true reward for SAC), the critic update, the actor and temperature update
   (one backward pass), the target update with the rest of ``SAC.update``, the method's own work
   per step (``on_step``: LDRE and reward-model updates) and what is left, Python between them.
2. Operators, by ``torch.profiler`` self time per env step, grouped as matrix products,
   element-wise, copies and casts, optimiser and autograd; the product rate reached (the
   products' FLOPs as the profiler counts them over their self time) beside the peak of
   ``bench/throughput_limit.py`` measured in the same run. The profiler costs time per operator
   and its own allocations (page faults), so this pass's absolute times run high, small
   operators most; pass 1 is the breakdown, pass 2 says which operators are under it.

Writes ``bench/results/profile_step.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from machine import cpu_flags
from throughput import _config
from throughput_limit import env_step_seconds, product_rate
from torch.profiler import ProfilerActivity, profile

from backend.compose import build_trainer
from backend.learner.config import Method, Precision, SACConfig
from backend.learner.precision import compute_dtype, dtype_name
from backend.learner.trainer import Progress, Trainer

PHASES = (
    "env_step",
    "act",
    "replay_sample",
    "reward",
    "sac_critic",
    "sac_actor_temperature",
    "sac_target_and_rest",
    "method_on_step",
)
PRODUCTS = {"aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm", "aten::matmul", "aten::linear"}
COPIES = {"aten::copy_", "aten::_to_copy", "aten::to", "aten::index_select", "aten::cat", "aten::clone"}


def _group(op: str) -> str:
    if op in PRODUCTS:
        return "products"
    if op in COPIES:
        return "copies_casts"
    if "adam" in op.lower() or op.startswith("Optimizer") or op == "aten::zero_":
        return "optimiser"
    if op.startswith("aten::"):
        return "elementwise_other_aten"
    return "autograd_python"


class PhaseClock:
    """Wall-clock seconds spent inside each wrapped call (a call inside another counts in both)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.on = False

    def wrap(self, obj: Any, name: str, label: str) -> None:
        """Shadow ``obj.name`` with a timed call of it."""
        fn = getattr(obj, name)

        def timed(*a: Any, **k: Any) -> Any:
            if not self.on:
                return fn(*a, **k)
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.seconds[label] += time.perf_counter() - t0

        setattr(obj, name, timed)


def _instrument(trainer: Trainer, clock: PhaseClock) -> None:
    clock.wrap(trainer.env, "step", "env_step")
    clock.wrap(trainer.sac, "act", "act")
    clock.wrap(trainer.replay, "sample", "replay_sample")
    clock.wrap(trainer, "_rewards", "reward")
    clock.wrap(trainer.sac, "_critic_step", "sac_critic")
    clock.wrap(trainer.sac, "_actor_step", "sac_actor_temperature")
    clock.wrap(trainer.sac, "update", "sac_update")
    clock.wrap(trainer.algo, "on_step", "method_on_step")


def _window(warmup: int, steps: int, start: Callable[[], None], stop: Callable[[], None]) -> Any:
    """A progress callback that calls ``start`` at the first episode end after ``warmup``
    learning steps and ``stop`` once ``steps`` more env steps have passed (whole episodes)."""
    state: dict[str, Any] = {}

    def on_progress(p: Progress) -> bool:
        if p.phase != "learning" or p.learning_steps < warmup:
            return True
        if "from" not in state:
            start()
            state["from"], state["t0"] = p.env_steps, time.perf_counter()
            return True
        if p.env_steps - state["from"] < steps:
            return True
        stop()
        state["wall"] = time.perf_counter() - state["t0"]
        state["steps"] = p.env_steps - state["from"]
        return False

    on_progress.state = state  # type: ignore[attr-defined]
    return on_progress


def time_phases(method: Method, args: argparse.Namespace) -> dict[str, Any]:
    """The loop's phases by wall clock, without the profiler (whose per-operator cost would
    inflate the small operators)."""
    trainer = build_trainer(_config(method, args, Precision.AUTO, args.warmup + args.steps + 1000), None)
    clock = PhaseClock()
    _instrument(trainer, clock)
    cb = _window(args.warmup, args.steps, lambda: setattr(clock, "on", True), lambda: setattr(clock, "on", False))
    trainer.train(cb)
    trainer.close()
    n, wall = cb.state["steps"], cb.state["wall"] * 1000
    ms = {k: v * 1000 / n for k, v in clock.seconds.items()}
    update = ms.pop("sac_update", 0.0)
    ms["sac_target_and_rest"] = max(0.0, update - ms.get("sac_critic", 0.0) - ms.get("sac_actor_temperature", 0.0))
    phases = {ph: ms.get(ph, 0.0) for ph in PHASES}
    # The method's reward is computed inside no other phase; on_step may call SAC's act for
    # its own rollouts, which is then counted in both (rare: not in these methods' loops).
    phases["python_between"] = max(0.0, wall / n - sum(phases.values()))
    return {
        "env_steps": n,
        "ms_per_step": wall / n,
        "env_steps_per_s": 1000 * n / wall,
        "phases_ms_per_step": phases,
        "phase_shares": {k: v / (wall / n) for k, v in phases.items()},
    }


def profile_operators(method: Method, args: argparse.Namespace) -> dict[str, Any]:
    """The operators under the loop, by ``torch.profiler`` self time per env step."""
    trainer = build_trainer(_config(method, args, Precision.AUTO, args.warmup + args.steps + 1000), None)
    prof = profile(activities=[ProfilerActivity.CPU], with_flops=True)
    cb = _window(args.warmup, args.steps, prof.__enter__, lambda: prof.__exit__(None, None, None))
    trainer.train(cb)
    trainer.close()
    n = cb.state["steps"]
    events = prof.key_averages()
    groups: dict[str, float] = defaultdict(float)
    for e in events:
        groups[_group(e.key)] += e.self_cpu_time_total / 1000 / n
    top = sorted(events, key=lambda e: e.self_cpu_time_total, reverse=True)[: args.top]
    product_ms = sum(e.self_cpu_time_total for e in events if e.key in PRODUCTS) / 1000 / n
    product_flops = sum(e.flops for e in events if e.key in PRODUCTS) / n
    return {
        "profiled_ms_per_step": cb.state["wall"] * 1000 / n,
        "operator_groups_ms_per_step": dict(groups),
        "product_gflop_per_step": product_flops / 1e9,
        "product_gflops_reached": product_flops / (product_ms / 1000) / 1e9 if product_ms > 0 else None,
        "top_operators": [
            {"op": e.key, "calls_per_step": e.count / n, "self_ms_per_step": e.self_cpu_time_total / 1000 / n}
            for e in top
        ],
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=500, help="profiled environment steps per method")
    p.add_argument("--warmup", type=int, default=300, help="unprofiled training steps after the random ones")
    p.add_argument("--task", default="button-press")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch threads; each is profiled")
    p.add_argument("--device", default="cpu")
    p.add_argument("--top", type=int, default=15, help="operators listed per method")
    p.add_argument("--no-operators", action="store_true", help="skip the profiler pass (phases only)")
    p.add_argument("--out", default="bench/results/profile_step.json")
    p.add_argument("--data-dir", default="data")
    p.add_argument("--note", default="", help="how the machine was (idle, or what ran beside), kept in the JSON")
    p.add_argument("--methods", nargs="+", default=["sac", "ailp", "pebble"], choices=[m.value for m in Method])
    args = p.parse_args()
    dtype = compute_dtype(Precision.AUTO, torch.device(args.device))
    cfg = SACConfig()
    results: dict[str, Any] = {
        "settings": {
            "task": args.task,
            "steps": args.steps,
            "warmup": args.warmup,
            "precision": dtype_name(dtype),
            "cpu_flags": cpu_flags(),
            "torch": torch.__version__,
            "note": args.note,
        },
        "env_step_ms_alone": env_step_seconds(args.task) * 1000,
        "threads": {},
    }
    for threads in args.threads:
        torch.set_num_threads(threads)
        peak = product_rate(cfg.batch_size, cfg.hidden_sizes[0], cfg.hidden_sizes[0], dtype)
        per: dict[str, Any] = {"peak_gflops": peak / 1e9}
        run_args = argparse.Namespace(**{**vars(args), "threads": threads})  # RunConfig.threads
        for m in map(Method, args.methods):
            r = time_phases(m, run_args)
            print(
                f"{m.value}, {threads} thread(s): {r['ms_per_step']:.2f} ms per env step ({r['env_steps_per_s']:.1f}/s)"
            )
            for k, v in r["phases_ms_per_step"].items():
                print(f"  {k:24s} {v:7.2f} ms  {r['phase_shares'][k]:6.1%}")
            if not args.no_operators:
                ops = profile_operators(m, run_args)
                r["operators"] = ops
                print(f"  under the profiler: {ops['profiled_ms_per_step']:.2f} ms per env step")
                for k, v in sorted(ops["operator_groups_ms_per_step"].items(), key=lambda kv: -kv[1]):
                    print(f"  [ops] {k:22s} {v:7.2f} ms")
                reached, gflop = ops["product_gflops_reached"], ops["product_gflop_per_step"]
                print(f"  products: {gflop:.2f} GFLOP per step at {reached:.0f} GFLOP/s (peak {peak / 1e9:.0f})")
            per[m.value] = r
        results["threads"][str(threads)] = per
    print(f"{results['settings']['precision']} products; {results['settings']['cpu_flags']}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
