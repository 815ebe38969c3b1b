"""Milliseconds per SAC update, eager against ``torch.compile`` (Inductor) of the networks'
forwards, in one process, interleaved: the candidate from issue 24 for the work between the
products (casts, activations, autograd), which is most of what separates a loop from its limit.

    python bench/compile_update.py --threads 1 --precision bfloat16 float32

The critics' and the actor's forwards are compiled (AOTAutograd compiles their backward with
them); the optimiser steps and the target update stay eager. Compilation is timed apart, over
the first updates. Each repeat times ``--updates`` updates of each agent in turn, on the same
fixed batches as ``bench/sac_update.py``. Appends to ``bench/results/compile_update.json``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import torch
from results_log import append_entry, machine_stamp, spread
from sac_update import ACT_DIM, OBS_DIM, _batches

from backend.learner.config import Precision, SACConfig
from backend.learner.memory import keep_freed_memory
from backend.learner.sac import SAC, Batch

COMPILE_UPDATES = 5


def _agent(cfg: SACConfig, batches: list[Batch], compiled: bool, warmup: int) -> tuple[SAC, float]:
    sac = SAC(OBS_DIM, ACT_DIM, cfg, torch.device("cpu"), seed=0)
    seconds = 0.0
    if compiled:
        t0 = time.perf_counter()
        for net in (sac.critic, sac.critic_target):
            net.forward = torch.compile(net.forward)  # type: ignore[method-assign]
        sac.actor.sample = torch.compile(sac.actor.sample)  # type: ignore[method-assign]
        for i in range(COMPILE_UPDATES):
            sac.update(batches[i % len(batches)])
        seconds = time.perf_counter() - t0
    for i in range(warmup):
        sac.update(batches[i % len(batches)])
    return sac, seconds


def measure(precision: Precision, updates: int, repeats: int, warmup: int) -> dict[str, Any]:
    cfg = SACConfig(precision=precision)
    batches = _batches(8, cfg.batch_size)
    agents = {"eager": _agent(cfg, batches, False, warmup), "compiled": _agent(cfg, batches, True, warmup)}
    samples: dict[str, list[float]] = {name: [] for name in agents}
    for _ in range(repeats):
        for name, (sac, _) in agents.items():
            t0 = time.perf_counter()
            for i in range(updates):
                sac.update(batches[i % len(batches)])
            samples[name].append((time.perf_counter() - t0) / updates * 1000)
    out: dict[str, Any] = {name: spread(s) for name, s in samples.items()}
    out["compile_seconds"] = agents["compiled"][1]
    out["compiled_over_eager"] = out["compiled"]["median"] / out["eager"]["median"]
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--precision", type=Precision, nargs="+", default=[Precision.BFLOAT16, Precision.FLOAT32])
    p.add_argument("--updates", type=int, default=100, help="updates per timed repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--warmup", type=int, default=30)
    p.add_argument("--note", default="", help="how the machine was (idle, or what ran beside)")
    p.add_argument("--out", default="bench/results/compile_update.json")
    args = p.parse_args()
    keep_freed_memory()
    torch.set_num_threads(args.threads)
    entry: dict[str, Any] = {
        "threads": args.threads,
        **machine_stamp(),
        "note": args.note,
        "ms_per_update": {},
    }
    for precision in args.precision:
        r = measure(precision, args.updates, args.repeats, args.warmup)
        entry["ms_per_update"][precision.value] = r
        print(
            f"{precision.value:9s} eager {r['eager']['median']:6.2f} ms, compiled {r['compiled']['median']:6.2f} ms"
            f" ({r['compiled_over_eager']:.2f}x), compiling took {r['compile_seconds']:.1f} s",
            flush=True,
        )
    append_entry(Path(args.out), entry)


if __name__ == "__main__":
    main()
