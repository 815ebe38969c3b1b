"""Milliseconds per operator of one SAC update at the paper's sizes, by wall clock: each aten
operator timed around its own kernel by a dispatch mode, on the fixed batches of
``bench/sac_update.py`` (no simulator, no reward model). Matrix products are listed by their
operands' shapes (``T``: a transposed operand), the rest by operator.

    python bench/op_time.py --threads 1 2 --precision float32

Unlike ``bench/profile_step.py``'s profiler pass, nothing is recorded per call but a sum, so the
kernels' times stay near their times in a plain update: the sum over operators is printed beside
the plain update's time, and their difference is what runs outside the operators (autograd's
engine, Python). The mode's own work between operators leaves their operands a little colder in
cache, so each operator's time is an upper bound. Appends to ``bench/results/op_time.json``.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import torch
from results_log import append_entry, machine_stamp
from sac_update import ACT_DIM, OBS_DIM, _batches
from throughput_limit import PRODUCTS
from torch.utils._python_dispatch import TorchDispatchMode

from backend.learner.config import Precision, SACConfig
from backend.learner.memory import keep_freed_memory
from backend.learner.precision import compute_dtype, dtype_name
from backend.learner.sac import SAC


def _shape_label(arg: torch.Tensor) -> str:
    transposed = arg.dim() == 2 and arg.stride(0) == 1 and arg.shape[1] > 1
    return "x".join(map(str, arg.shape)) + ("T" if transposed else "")


class OperatorClock(TorchDispatchMode):
    """Sums the wall time and the calls of each operator (each product by its operands' shapes)."""

    def __init__(self) -> None:
        super().__init__()
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self.calls: defaultdict[str, int] = defaultdict(int)

    def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
        t0 = time.perf_counter()
        out = func(*args, **(kwargs or {}))
        spent = time.perf_counter() - t0
        key = str(func.overloadpacket.__name__)
        if func in PRODUCTS:
            key += " " + " @ ".join(_shape_label(a) for a in args if isinstance(a, torch.Tensor))
        self.seconds[key] += spent
        self.calls[key] += 1
        return out


def time_operators(threads: int, updates: int, warmup: int, precision: Precision) -> dict[str, Any]:
    """One update's plain time, and each operator's, in ms per update (over ``updates`` updates)."""
    torch.set_num_threads(threads)
    sac = SAC(OBS_DIM, ACT_DIM, SACConfig(precision=precision), torch.device("cpu"), seed=0)
    batches = _batches(8, sac.cfg.batch_size)
    for i in range(warmup):
        sac.update(batches[i % len(batches)])
    t0 = time.perf_counter()
    for i in range(updates):
        sac.update(batches[i % len(batches)])
    plain = (time.perf_counter() - t0) / updates * 1000
    clock = OperatorClock()
    with clock:
        for i in range(updates):
            sac.update(batches[i % len(batches)])
    per_update = {k: v / updates * 1000 for k, v in sorted(clock.seconds.items(), key=lambda kv: -kv[1])}
    products = sum(v for k, v in per_update.items() if " " in k)
    return {
        "plain_ms_per_update": plain,
        "operators_ms_per_update": sum(per_update.values()),
        "products_ms_per_update": products,
        "other_operators_ms_per_update": sum(per_update.values()) - products,
        "operators": {k: {"ms": v, "calls": clock.calls[k] / updates} for k, v in per_update.items()},
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--updates", type=int, default=200, help="updates timed, plain and then per operator")
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--precision", type=Precision, default=Precision.AUTO, choices=list(Precision))
    p.add_argument("--top", type=int, default=25, help="operators printed per thread count")
    p.add_argument("--note", default="", help="how the machine was (idle, or what ran beside), kept in the JSON")
    p.add_argument("--out", default="bench/results/op_time.json")
    args = p.parse_args()
    keep_freed_memory()  # as build_trainer does
    entry: dict[str, Any] = {
        "precision": args.precision.value,
        "products_dtype": dtype_name(compute_dtype(args.precision, torch.device("cpu"))),
        **machine_stamp(),
        "note": args.note,
        "threads": {},
    }
    for threads in args.threads:
        r = time_operators(threads, args.updates, args.warmup, args.precision)
        entry["threads"][str(threads)] = r
        print(
            f"{threads} thread(s), {entry['products_dtype']}: {r['plain_ms_per_update']:.2f} ms per update plain;"
            f" operators {r['operators_ms_per_update']:.2f} (products {r['products_ms_per_update']:.2f},"
            f" others {r['other_operators_ms_per_update']:.2f})"
        )
        for name, op in list(r["operators"].items())[: args.top]:
            print(f"  {op['ms']:7.3f} ms {op['calls']:6.1f} calls  {name}")
    append_entry(Path(args.out), entry)


if __name__ == "__main__":
    main()
