"""Milliseconds of one AILP preference-loss update (``LDRE.update`` on ``ldre.pref_batch_size``
pairs of 250-step trajectories, log pi_k from SAC's actor at the paper's sizes), with each
distinct trajectory of the minibatch run once (now) and every mention run (``repeated``, as
before), in interleaved repeats after a warm-up; and what that costs per environment step at
one update every ``ldre.update_interval`` steps.

    python bench/pref_loss_update.py --threads 1 --repeats 3

Why it exists: the update runs every trajectory step of its pairs through the actor (3 x 256)
for log pi_k, 16 pairs x 2 x 250 = 8,000 rows every 20 environment steps: about 5 % of a SAC
update's products per step, more than anything else AILP adds to SAC. Labels follow a run's
schedule (``reward_update.py``'s): few labels early in a run, on few trajectories, repeat them
most. Appends an entry with the CPU flags to ``bench/results/pref_loss_update.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from results_log import append_entry  # noqa: E402
from reward_update import ACT, OBS, _every_mention, _run_like_labels, _store  # noqa: E402

from backend.learner import ldre as ldre_module  # noqa: E402
from backend.learner.config import LDREConfig, SACConfig  # noqa: E402
from backend.learner.expansion import Comparison  # noqa: E402
from backend.learner.ldre import LDRE  # noqa: E402
from backend.learner.memory import keep_freed_memory  # noqa: E402
from backend.learner.sac import SAC  # noqa: E402
from backend.learner.trajectory_store import TrajectoryStore, distinct  # noqa: E402
from backend.machine import machine_info  # noqa: E402

CPU = torch.device("cpu")


def _ms_per_update(
    variant: str, ldre: LDRE, sac: SAC, prefs: list[Comparison], store: TrajectoryStore, updates: int, seed: int
) -> tuple[float, float]:
    """Median milliseconds of ``updates`` updates on minibatches drawn as a run draws them, and
    the distinct share of their trajectory mentions."""
    cfg = ldre.cfg
    rng = np.random.default_rng(seed)  # the same minibatches for every variant
    ldre_module.distinct = _every_mention if variant == "repeated" else distinct  # type: ignore[assignment]
    times, kept, mentions = [], 0, 0
    try:
        for _ in range(updates):
            idx = rng.choice(len(prefs), size=min(cfg.pref_batch_size, len(prefs)), replace=False)
            batch = [prefs[i] for i in sorted(idx.tolist())]
            ids = [i for p in batch for i in (p.first, p.second)]
            kept, mentions = kept + len(set(ids)), mentions + len(ids)
            start = time.perf_counter()
            ldre.update(None, None, batch, store, sac.actor)
            times.append(time.perf_counter() - start)
    finally:
        ldre_module.distinct = distinct
    return 1000 * statistics.median(times), kept / mentions


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--labels", type=int, nargs="+", default=[20, 200], help="labels in the window")
    p.add_argument("--updates", type=int, default=20, help="updates timed per repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--note", default="", help="how the machine was (idle, or what ran beside)")
    p.add_argument("--out", default=str(ROOT / "bench/results/pref_loss_update.json"))
    args = p.parse_args()
    for flag in ("updates", "repeats", "threads"):
        if getattr(args, flag) < 1:
            p.error(f"--{flag} must be at least 1")
    if min(args.labels) < 1:
        p.error("--labels must be at least 1")
    torch.set_num_threads(args.threads)
    keep_freed_memory()  # as every training process runs (backend/compose.py)
    cfg = LDREConfig()
    sac = SAC(OBS, ACT, SACConfig(), CPU, seed=0)
    ldre = LDRE(OBS, ACT, cfg, CPU)
    variants = ["now", "repeated"]
    results = {}
    for labels in args.labels:
        rng = np.random.default_rng(0)
        trajectories, prefs = _run_like_labels(labels, 250, rng)
        store = _store(trajectories, 250, rng)
        for name in variants:
            _ms_per_update(name, ldre, sac, prefs, store, 2, seed=99)  # warm-up
        times: dict[str, list[float]] = {name: [] for name in variants}
        share = 0.0
        for r in range(args.repeats):
            for name in variants:
                ms, share = _ms_per_update(name, ldre, sac, prefs, store, args.updates, seed=r)
                times[name].append(ms)
        medians = {name: statistics.median(t) for name, t in times.items()}
        for name, t in times.items():
            print(
                f"{labels:4d} labels, {name:8s} {medians[name]:6.1f} ms per update [{min(t):.1f}, {max(t):.1f}]; "
                f"{medians[name] / cfg.update_interval:.2f} ms per environment step"
            )
        ratio = medians["repeated"] / medians["now"]
        print(f"{labels:4d} labels: distinct per mention {share:.2f}; repeated/now {ratio:.2f}")
        results[str(labels)] = {
            "trajectories": trajectories,
            "distinct_per_mention": share,
            "ms_per_update": times,
            "median_ms_per_update": medians,
            "median_ms_per_env_step": {k: v / cfg.update_interval for k, v in medians.items()},
            "repeated_over_now": ratio,
        }
    append_entry(
        Path(args.out),
        {
            "settings": {k: getattr(args, k) for k in ("labels", "updates", "repeats", "threads", "note")},
            "machine": machine_info(),
            "torch": torch.__version__,
            "by_labels": results,
        },
    )


if __name__ == "__main__":
    main()
