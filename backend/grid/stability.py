"""What a learning curve says beyond its last point: the area under it, when it first reaches a
success threshold and whether it stays there, whether it collapses afterwards, and where it
starts (the policy that pre-training alone gives).

A cell's evaluations 2,500 steps apart can swing by 0.5 to 1.0 in success, so its final point
is mostly noise; the area under the curve (the mean over every evaluation of the budget,
learning step 0 included) is the report's headline. Pure functions of one curve: evaluation
index -> value, as :meth:`backend.grid.results.CellState.points` gives it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

THRESHOLD = 0.9
"""Success that counts as reached."""
STABLE_AFTER = 2
"""Reached stably: at the threshold at an evaluation and at the next ``STABLE_AFTER`` ones."""
COLLAPSED_BELOW = 0.5
"""A cell that reached the threshold and ended below this has collapsed."""
WEAK_START = 0.1
"""A task whose cells succeed this often on average at learning step 0, after reward-free
pre-training and before any feedback, is weak evidence: the learner need not learn anything
there to score, only keep what it has (1 success in 10 rollouts)."""

Curve = Mapping[int, float]
"""Evaluation index (learning step / evaluation interval) -> value."""


def area(curve: Curve, last: int) -> float | None:
    """The mean over the evaluations 0..``last``; None unless every one of them is there (a
    cell cut short has no area at this budget)."""
    values = [curve.get(k) for k in range(last + 1)]
    if any(v is None for v in values):
        return None
    return float(np.mean(np.asarray(values, dtype=float)))


def first_reach(success: Curve, last: int, stable: bool = False) -> int | None:
    """The first evaluation index at which success is at least :data:`THRESHOLD` (and, if
    ``stable``, also at the next :data:`STABLE_AFTER` evaluations, all within the budget), or
    None: never. A reach too close to the budget's end to be confirmed is not stable."""
    for k in range(last + 1):
        span = range(k, k + (STABLE_AFTER if stable else 0) + 1)
        if span[-1] > last:
            return None
        if all(success.get(j, -1.0) >= THRESHOLD for j in span):
            return k
    return None


def collapsed(success: Curve, last: int) -> bool:
    """Reached the threshold at some evaluation and ended the budget below
    :data:`COLLAPSED_BELOW`."""
    end = success.get(last)
    return end is not None and end < COLLAPSED_BELOW and first_reach(success, last) is not None


@dataclass(frozen=True)
class Reach:
    """Learning steps to the threshold over a set of cells."""

    steps: Sequence[int | None]
    """Per cell, the learning steps of the first reach (None: never)."""

    @property
    def never(self) -> int:
        return sum(1 for s in self.steps if s is None)

    def median(self) -> float | None:
        """The median over the cells, a never counting as later than any reach; None when the
        median cell never reached it."""
        if not self.steps:
            return None
        m = float(np.median([np.inf if s is None else float(s) for s in self.steps]))
        return None if np.isinf(m) else m

    def __str__(self) -> str:
        m = self.median()
        shown = "never" if m is None else f"{m / 1000:g}k"
        return f"{shown} (never: {self.never}/{len(self.steps)})"


def performance_profile(scores: Sequence[np.ndarray], taus: np.ndarray) -> np.ndarray:
    """The score distribution of Agarwal et al. (2021): per threshold τ, the fraction of runs
    scoring above τ, each task weighted equally (rliable's ``run_score_distribution`` on a
    rectangular grid; here tasks may hold different numbers of runs)."""
    per_task = [(np.asarray(s, dtype=float)[:, None] > taus[None, :]).mean(axis=0) for s in scores]
    return np.asarray(np.mean(per_task, axis=0))


def profile_band(
    scores: Sequence[np.ndarray], taus: np.ndarray, rng: np.random.Generator, reps: int = 2000, confidence: float = 0.95
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The profile with its stratified-bootstrap percentile band: (point, low, high) per τ."""
    boot = np.empty((reps, len(taus)))
    draws = [np.asarray(s, dtype=float)[rng.integers(0, len(s), size=(reps, len(s)))] for s in scores]
    for r in range(reps):
        boot[r] = performance_profile([d[r] for d in draws], taus)
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(boot, [tail, 100 - tail], axis=0)
    return performance_profile(scores, taus), low, high
