"""Seconds per epoch of one PEBBLE reward update (the ensemble of ``reward_ensemble.py``) at the
paper's sizes, as trained now (each distinct trajectory of a minibatch through the members once,
activations in place), as before (every mention of a trajectory run through them: ``repeated``),
and, where bfloat16 products are native, with ``pebble.precision = bfloat16``; in interleaved
repeats (now, repeated, bfloat16, now, ...) after a warm-up.

    python bench/reward_update.py --labels 160 --threads 1 --repeats 3

Why it exists: late in a run a reward update takes up to ``pebble.max_epochs`` (50) epochs over
every label, and each epoch runs the steps of the labelled trajectories through the members. In
the window-open grid cells (1 thread, AVX512-BF16) that took about 170 s per update at 160
labels, against about 65 s for the 5,000 environment steps between updates, so it, not SAC, set
the PEBBLE family's wall time. ``bench/throughput.py`` (1,500 steps, one update on few labels)
does not see it.

The labels follow a run's schedule (``FeedbackConfig``'s defaults): pre-training leaves 40
trajectories; each round adds ``query_interval`` / 250 new ones and asks ``prefs_per_round``
pairs among the ``pool_size`` most recent. Pairs are drawn uniformly there, as the first round
is. Entropy selection (the default) on an untrained ensemble's returns repeated trajectories
about as often: 0.59 distinct per mention in a minibatch at 160 labels, against 0.61 for uniform
pairs (2026-12-24); a trained ensemble's uncertainty may concentrate them more. Trajectories
are random (the time does not depend on the values), 250 steps as Meta-World's. Appends an
entry with the CPU flags to ``bench/results/reward_update.json``.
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

from backend.learner.algorithms import reward_ensemble  # noqa: E402
from backend.learner.config import FeedbackConfig, PebbleConfig, Precision  # noqa: E402
from backend.learner.expansion import Comparison  # noqa: E402
from backend.learner.memory import keep_freed_memory  # noqa: E402
from backend.learner.precision import native_bfloat16  # noqa: E402
from backend.learner.trajectory import Trajectory  # noqa: E402
from backend.learner.trajectory_store import TrajectoryStore, distinct  # noqa: E402
from backend.machine import machine_info  # noqa: E402

CPU = torch.device("cpu")
OBS, ACT = 39, 4  # Meta-World v3


def _store(trajectories: int, steps: int, rng: np.random.Generator) -> TrajectoryStore:
    store = TrajectoryStore(CPU)
    for _ in range(trajectories):
        zeros = np.zeros(steps)
        store.add(
            Trajectory(
                obs=rng.normal(size=(steps, OBS)),
                actions=rng.uniform(-1, 1, size=(steps, ACT)),
                next_obs=rng.normal(size=(steps, OBS)),
                rewards=zeros,
                successes=zeros,
                terminated=zeros,
                qpos=np.zeros((steps, 9)),
                qvel=np.zeros((steps, 9)),
            )
        )
    return store


def _run_like_labels(labels: int, steps: int, rng: np.random.Generator) -> tuple[int, list[Comparison]]:
    """Trajectories and labels as a run makes them (see the module's docstring)."""
    fb = FeedbackConfig()
    trajectories = 10_000 // steps  # pre-training's 10,000 steps
    prefs: list[Comparison] = []
    while len(prefs) < labels:
        trajectories += fb.query_interval // steps
        pool = np.arange(max(0, trajectories - fb.pool_size), trajectories)
        pairs = [(a, b) for k, a in enumerate(pool) for b in pool[k + 1 :]]
        for j in rng.choice(len(pairs), size=min(fb.prefs_per_round, labels - len(prefs)), replace=False):
            a, b = pairs[j]
            prefs.append(Comparison(int(a), int(b), float(rng.integers(2))))
    return trajectories, prefs


def _every_mention(ids: list[int], device: torch.device) -> tuple[list[int], torch.Tensor]:
    """The code before ``distinct``: each mention of a trajectory its own forward pass."""
    return list(ids), torch.arange(len(ids), device=device)


def _seconds_per_epoch(variant: str, prefs: list[Comparison], store: TrajectoryStore, epochs: int) -> float:
    precision = Precision.BFLOAT16 if variant == "bfloat16" else Precision.FLOAT32
    cfg = PebbleConfig(max_epochs=epochs, accuracy_stop=1.0, precision=precision)  # every epoch runs
    ensemble = reward_ensemble.RewardEnsemble(OBS, ACT, cfg, CPU, seed=0)
    reward_ensemble.distinct = _every_mention if variant == "repeated" else distinct  # type: ignore[assignment]
    try:
        start = time.perf_counter()
        ensemble.train(prefs, store, np.random.default_rng(0))
        return (time.perf_counter() - start) / epochs
    finally:
        reward_ensemble.distinct = distinct


def _distinct_share(prefs: list[Comparison], batch_size: int, rng: np.random.Generator) -> float:
    """Distinct trajectories per mention in an epoch's minibatches, as ``train`` draws them."""
    order = rng.permutation(len(prefs))
    mentions = kept = 0
    for start in range(0, len(prefs), batch_size):
        ids = [i for k in order[start : start + batch_size] for i in (prefs[k].first, prefs[k].second)]
        mentions += len(ids)
        kept += len(set(ids))
    return kept / mentions


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--labels", type=int, default=160, help="preference pairs in the update")
    p.add_argument("--steps", type=int, default=250, help="steps per trajectory")
    p.add_argument("--epochs", type=int, default=3, help="epochs timed per repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--note", default="", help="how the machine was (idle, or what ran beside)")
    p.add_argument("--out", default=str(ROOT / "bench/results/reward_update.json"))
    args = p.parse_args()
    for flag in ("labels", "steps", "epochs", "repeats", "threads"):
        if getattr(args, flag) < 1:
            p.error(f"--{flag} must be at least 1")
    torch.set_num_threads(args.threads)
    keep_freed_memory()  # as every training process runs (backend/compose.py)
    rng = np.random.default_rng(0)
    trajectories, prefs = _run_like_labels(args.labels, args.steps, rng)
    store = _store(trajectories, args.steps, rng)
    share = _distinct_share(prefs, PebbleConfig().batch_size, rng)
    print(f"{args.labels} labels on {trajectories} trajectories; distinct per mention in a minibatch: {share:.2f}")
    variants = ["now", "repeated", *(["bfloat16"] if native_bfloat16(CPU) else [])]
    for name in variants:
        _seconds_per_epoch(name, prefs, store, 1)  # warm-up
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name in variants:
            times[name].append(_seconds_per_epoch(name, prefs, store, args.epochs))
    medians = {name: statistics.median(t) for name, t in times.items()}
    max_epochs = PebbleConfig().max_epochs
    for name, t in times.items():
        print(
            f"{name:8s} {medians[name]:.2f} s per epoch [{min(t):.2f}, {max(t):.2f}]; "
            f"a {max_epochs}-epoch update: {medians[name] * max_epochs:.0f} s"
        )
    ratios = {f"{name}_over_now": medians[name] / medians["now"] for name in variants[1:]}
    for name, ratio in ratios.items():
        print(f"{name}: {ratio:.2f}")
    append_entry(
        Path(args.out),
        {
            "settings": {k: getattr(args, k) for k in ("labels", "steps", "epochs", "repeats", "threads", "note")},
            "machine": machine_info(),
            "trajectories": trajectories,
            "distinct_per_mention": share,
            "torch": torch.__version__,
            "seconds_per_epoch": times,
            "median_seconds_per_epoch": medians,
            **ratios,
        },
    )


if __name__ == "__main__":
    main()
