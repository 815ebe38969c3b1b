"""What the machine allows a training loop, measured in the same run as the loop itself
(``bench/throughput.py``): the matrix-product rate at the networks' own shape and precision,
the floating-point operations the networks do per environment step (counted by torch's
``FlopCounterMode`` over an episode of the real loop), and the simulator's own step time.

One environment step of SAC-style training is one step of the simulator plus one update, so

    limit (env steps/s) = 1 / (FLOPs per env step / peak FLOP/s + env step seconds)

which no loop can beat: it assumes every product runs at the peak and nothing else costs time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from backend.envs import make_env
from backend.learner.trainer import Progress


def product_rate(rows: int, inner: int, cols: int, dtype: torch.dtype, seconds: float = 1.0) -> float:
    """FLOP/s of ``(rows x inner) @ (inner x cols)`` in ``dtype`` on the current torch threads,
    the best of a few timed bursts after a warm-up."""
    a = torch.randn(rows, inner).to(dtype)
    b = torch.randn(inner, cols).to(dtype)
    flops = 2.0 * rows * inner * cols
    for _ in range(20):
        a @ b
    best = 0.0
    for _ in range(5):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds / 5:
            a @ b
            n += 1
        best = max(best, n * flops / (time.perf_counter() - t0))
    return best


def env_step_seconds(task: str, steps: int = 2000, seed: int = 0) -> float:
    """The simulator's own time per step, with uniform random actions (resets not counted)."""
    env = make_env(task, seed=seed)
    rng = np.random.default_rng(seed)
    env.reset()
    spent, done = 0.0, 0
    try:
        while done < steps:
            action = rng.uniform(-1.0, 1.0, env.act_dim).astype(np.float32)
            t0 = time.perf_counter()
            result = env.step(action)
            spent += time.perf_counter() - t0
            done += 1
            if result.terminated or result.truncated:
                env.reset()
    finally:
        env.close()
    return spent / steps


class FlopWindow:
    """A progress callback that counts the FLOPs of the loop between the first episode boundary
    at or after ``start`` learning steps and the next one (the counter slows the loop, so these
    steps are never timed)."""

    def __init__(self, start: int) -> None:
        self.start = start
        self.mode: FlopCounterMode | None = None
        self.from_steps = 0
        self.flops_per_step: float | None = None

    def __call__(self, p: Progress) -> bool:
        if p.phase != "learning" or p.learning_steps < self.start:
            return True
        if self.mode is None:
            self.mode = FlopCounterMode(display=False)
            self.mode.__enter__()
            self.from_steps = p.env_steps
            return True
        self.mode.__exit__(None, None, None)
        self.flops_per_step = self.mode.get_total_flops() / max(1, p.env_steps - self.from_steps)
        return False  # enough: stop the run


def count_flops(run: Callable[[Callable[[Progress], bool]], Any], start: int) -> float:
    """FLOPs per environment step of the loop that ``run`` starts with the given callback."""
    window = FlopWindow(start)
    run(window)
    if window.flops_per_step is None:
        raise RuntimeError("the run ended before a whole episode was counted")
    return window.flops_per_step


def limit(flops_per_step: float, peak_flops: float, env_seconds: float) -> float:
    """Env steps/s if every product ran at the peak and nothing but the simulator cost time."""
    return 1.0 / (flops_per_step / peak_flops + env_seconds)
