"""What the machine allows a training loop, measured in the same run as the loop itself
(``bench/throughput.py``): the matrix-product rate at the networks' own shape and precision,
the floating-point operations the networks do per environment step (counted by torch's
``FlopCounterMode`` over an episode of the real loop), and the simulator's own step time.

One environment step of SAC-style training is one step of the simulator plus one update, so

    limit (env steps/s) = 1 / (FLOPs per env step / peak FLOP/s + env step seconds)

which no loop can beat: it assumes every product runs at the peak and nothing else costs time.

That peak is reached only by products of that shape: the loop's others (the 43-wide input layer,
the one-column output layer, the transposed products of each backward pass) run slower alone.
So ``ProductLog`` also records every matrix product of the same episode, with its operands'
shapes, strides and dtypes, and ``products_seconds`` replays each distinct one alone, timed,
which gives a second bound:

    products limit (env steps/s) = 1 / (seconds of the loop's own products, each alone + env step seconds)

what the products allow at the shapes the loop actually runs. ``ProductLog`` also times those
products as they ran, in the loop, where their operands come cold from cache, which gives a third:

    loop-products limit (env steps/s) = 1 / (seconds of the loop's products, as they ran + env step seconds)

the most a loop can reach whose products run no faster than its own do: if it is under 0.8 of
the first limit, no change to the work between the products brings the loop to 0.8 of it. What
separates a loop from this bound is everything that is not a product: casts, activations, the
optimiser, autograd, Python.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.utils._python_dispatch import TorchDispatchMode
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


_aten = torch.ops.aten
PRODUCTS = frozenset({_aten.mm.default, _aten.addmm.default, _aten.bmm.default, _aten.baddbmm.default})
"""The matrix products the networks run (``FlopCounterMode`` counts the FLOPs of these)."""

TensorSpec = tuple[tuple[int, ...], tuple[int, ...], torch.dtype]
ProductCall = tuple[Any, tuple[Any, ...], tuple[tuple[str, Any], ...]]


def _spec(arg: Any) -> Any:
    if isinstance(arg, torch.Tensor):
        return (tuple(arg.shape), tuple(arg.stride()), arg.dtype)
    return arg


class ProductLog(TorchDispatchMode):
    """Counts each distinct matrix product dispatched while active: the operator, and each
    operand's shape, strides and dtype (a transposed operand takes another kernel path). It also
    sums the wall time of those products as they ran, on the loop's own operands, which are
    colder in cache than a replay's."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter[ProductCall] = Counter()
        self.seconds = 0.0

    def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
        kwargs = kwargs or {}
        if func not in PRODUCTS:
            return func(*args, **kwargs)
        self.calls[(func, tuple(_spec(a) for a in args), tuple(sorted(kwargs.items())))] += 1
        t0 = time.perf_counter()
        out = func(*args, **kwargs)
        self.seconds += time.perf_counter() - t0
        return out


def _operand(spec: Any) -> Any:
    if not (isinstance(spec, tuple) and len(spec) == 3 and isinstance(spec[2], torch.dtype)):
        return spec
    shape, stride, dtype = spec
    extent = 1 + sum((n - 1) * st for n, st in zip(shape, stride, strict=True))
    return torch.randn(max(1, extent)).to(dtype).as_strided(shape, stride)


def call_seconds(call: ProductCall, reps: int = 20, bursts: int = 5) -> float:
    """The best time of one product alone, on warm operands of its own layout."""
    func, specs, kwargs = call
    args = [_operand(s) for s in specs]
    kw = dict(kwargs)
    for _ in range(reps):
        func(*args, **kw)
    best = float("inf")
    for _ in range(bursts):
        t0 = time.perf_counter()
        for _ in range(reps):
            func(*args, **kw)
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def products_seconds(calls: Counter[ProductCall]) -> float:
    """Seconds the logged products take, each distinct one timed alone and counted as often as it ran."""
    return sum(n * call_seconds(call) for call, n in calls.items())


class FlopWindow:
    """A progress callback over two episodes of the loop, from the first episode boundary at or
    after ``start`` learning steps: the first counts the FLOPs and logs the matrix products, the
    second times the products as they run, under the product log alone (the FLOP counter's own
    work between operators would leave the products' operands colder still). The counters slow
    the loop, so these steps are never timed as the loop's."""

    def __init__(self, start: int) -> None:
        self.start = start
        self.mode: FlopCounterMode | None = None
        self.products = ProductLog()
        self.timed: ProductLog | None = None
        self.from_steps = 0
        self.steps = 0
        self.timed_steps = 0
        self.flops_per_step: float | None = None

    def __call__(self, p: Progress) -> bool:
        if p.phase != "learning" or p.learning_steps < self.start:
            return True
        if self.mode is None:
            self.mode = FlopCounterMode(display=False)
            self.products.__enter__()
            self.mode.__enter__()
            self.from_steps = p.env_steps
            return True
        if self.timed is None:
            self.mode.__exit__(None, None, None)
            self.products.__exit__(None, None, None)
            self.steps = max(1, p.env_steps - self.from_steps)
            self.flops_per_step = self.mode.get_total_flops() / self.steps
            self.timed = ProductLog()
            self.timed.__enter__()
            self.from_steps = p.env_steps
            return True
        self.timed.__exit__(None, None, None)
        self.timed_steps = max(1, p.env_steps - self.from_steps)
        return False  # enough: stop the run


@dataclass(frozen=True)
class LoopCount:
    """What one counted episode of a loop does per environment step."""

    flops: float
    """FLOPs, as ``FlopCounterMode`` counts them."""
    products_alone_seconds: float
    """Seconds of its matrix products, each replayed alone on warm operands (``products_seconds``)."""
    products_in_loop_seconds: float
    """Seconds of its matrix products as they ran in the loop, over the next episode
    (``ProductLog.seconds``; the log's own work between operators makes this an upper bound)."""


def count_flops(run: Callable[[Callable[[Progress], bool]], Any], start: int) -> LoopCount:
    """FLOPs per environment step of the loop that ``run`` starts with the given callback, and
    the seconds per environment step its matrix products take, each alone and in the loop."""
    window = FlopWindow(start)
    run(window)
    if window.flops_per_step is None or window.timed is None or window.timed_steps == 0:
        raise RuntimeError("the run ended before two whole episodes were counted")
    return LoopCount(
        window.flops_per_step,
        products_seconds(window.products.calls) / window.steps,
        window.timed.seconds / window.timed_steps,
    )


def limit(flops_per_step: float, peak_flops: float, env_seconds: float) -> float:
    """Env steps/s if every product ran at the peak and nothing but the simulator cost time."""
    return 1.0 / (flops_per_step / peak_flops + env_seconds)


def products_limit(product_seconds_per_step: float, env_seconds: float) -> float:
    """Env steps/s if the loop's own products, at the speed given (each alone, or as they ran in
    the loop), and the simulator were all it did."""
    return 1.0 / (product_seconds_per_step + env_seconds)
