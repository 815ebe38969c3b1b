"""Milliseconds per SAC update at the paper's sizes (actor and critics 3x256, batch 512), alone:
no environment, no reward model, the same fixed batches. What changes in ``learner/sac.py`` or
``learner/networks.py`` show here first, without the simulator's noise.

    python bench/sac_update.py --threads 1 2 --label after
    git worktree add /tmp/old <ref> && PYTHONPATH=/tmp/old python bench/sac_update.py --label before

Each thread count is timed ``--repeats`` times over ``--updates`` updates after a warm-up; the
median and the range are reported. With ``--keep-freed-memory`` the process first raises
glibc's allocator thresholds as ``build_trainer`` does (``learner/memory.py``; absent from old
checkouts, then skipped). Appends to ``bench/results/sac_update.json``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from results_log import append_entry, machine_stamp, spread

from backend.learner.config import Precision, SACConfig
from backend.learner.sac import SAC, Batch

OBS_DIM, ACT_DIM = 39, 4  # Meta-World v3


def _batches(n: int, batch_size: int) -> list[Batch]:
    g = torch.Generator().manual_seed(0)
    return [
        Batch(
            torch.randn(batch_size, OBS_DIM, generator=g),
            torch.rand(batch_size, ACT_DIM, generator=g) * 2 - 1,
            torch.randn(batch_size, generator=g),
            torch.randn(batch_size, OBS_DIM, generator=g),
            torch.ones(batch_size),
        )
        for _ in range(n)
    ]


def time_updates(
    threads: int, updates: int, repeats: int, warmup: int, precision: Precision = Precision.FLOAT32
) -> list[float]:
    torch.set_num_threads(threads)
    cfg = SACConfig(precision=precision)
    sac = SAC(OBS_DIM, ACT_DIM, cfg, torch.device("cpu"), seed=0)
    batches = _batches(8, cfg.batch_size)
    for i in range(warmup):
        sac.update(batches[i % len(batches)])
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(updates):
            sac.update(batches[i % len(batches)])
        samples.append((time.perf_counter() - t0) / updates * 1000)
    return samples


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--updates", type=int, default=100, help="updates per timed repeat")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--label", default="", help="what was measured (a commit, before or after)")
    p.add_argument("--keep-freed-memory", action="store_true", help="raise glibc's thresholds first")
    p.add_argument(
        "--precision",
        type=Precision,
        default=Precision.FLOAT32,
        choices=list(Precision),
        help="the hidden layers' products (bfloat16 is timed where it is native, or emulated)",
    )
    p.add_argument("--out", default="bench/results/sac_update.json")
    args = p.parse_args()
    kept = False
    if args.keep_freed_memory:
        try:
            from backend.learner.memory import keep_freed_memory
        except ImportError:  # a checkout from before it
            pass
        else:
            kept = keep_freed_memory()
    entry: dict[str, Any] = {
        "label": args.label,
        "kept_freed_memory": kept,
        "precision": args.precision.value,
        **machine_stamp(),
        "ms_per_update": {},
    }
    for threads in args.threads:
        s = time_updates(threads, args.updates, args.repeats, args.warmup, args.precision)
        entry["ms_per_update"][str(threads)] = spread(s)
        print(
            f"{args.label or 'this checkout'}, {args.precision.value}: {threads} thread(s) "
            f"{np.median(s):6.2f} ms per update "
            f"(range {min(s):.2f}-{max(s):.2f}); kept freed memory: {kept}",
            flush=True,
        )
    append_entry(Path(args.out), entry)


if __name__ == "__main__":
    main()
