"""Aggregate statistics of Agarwal et al. (2021), "Deep RL at the edge of the statistical
precipice": the interquartile mean over runs and tasks, stratified-bootstrap confidence
intervals, and the probability of improvement. Checked against ``rliable`` on fixed data
(tests/grid/test_stats.py); written here because rliable's bootstrap needs ``arch`` and
pandas 2, and because a grid's cells may be missing, so that tasks hold different numbers of
runs (rliable takes one rectangular matrix).

Scores of one method are given per task: ``list[np.ndarray]``, one 1-D array of runs (seeds)
per task, in the same task order for every method.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Scores = Sequence[np.ndarray]
"""Per task, the scores of its runs."""


def iqm(values: np.ndarray) -> np.ndarray:
    """The 25 % trimmed mean along the last axis (``scipy.stats.trim_mean(x, 0.25)``)."""
    n = values.shape[-1]
    cut = int(0.25 * n)
    ordered = np.sort(values, axis=-1)
    return np.asarray(ordered[..., cut : n - cut].mean(axis=-1))


def aggregate_iqm(scores: Scores) -> float:
    """IQM over every run of every task."""
    return float(iqm(np.concatenate([np.asarray(s, dtype=float) for s in scores])))


def _resample(scores: Scores, reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, total runs): each task's runs drawn with replacement within that task (strata)."""
    parts = []
    for s in scores:
        s = np.asarray(s, dtype=float)
        parts.append(s[rng.integers(0, len(s), size=(reps, len(s)))])
    return np.concatenate(parts, axis=1)


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float
    high: float
    """The 95 % (by default) percentile interval of the bootstrap distribution."""

    def __str__(self) -> str:
        return f"{self.value:.2f} [{self.low:.2f}, {self.high:.2f}]"


def _interval(point: float, boot: np.ndarray, confidence: float) -> Estimate:
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(boot, [tail, 100 - tail])
    return Estimate(point, float(low), float(high))


def iqm_estimate(scores: Scores, rng: np.random.Generator, reps: int = 2000, confidence: float = 0.95) -> Estimate:
    """IQM with its stratified-bootstrap percentile interval."""
    return _interval(aggregate_iqm(scores), iqm(_resample(scores, reps, rng)), confidence)


def _pairwise_greater(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 from all pairs, along the last axes: x (..., n), y (..., m)."""
    diff = x[..., :, None] - y[..., None, :]
    return np.asarray(((diff > 0) + 0.5 * (diff == 0)).mean(axis=(-2, -1)))


def probability_of_improvement(x: Scores, y: Scores) -> float:
    """P(X_m > Y_m) averaged over tasks m (the Mann-Whitney U statistic over n·m, per task)."""
    if len(x) != len(y):
        raise ValueError("x and y must hold the same tasks")
    pairs = zip(x, y, strict=True)
    return float(np.mean([_pairwise_greater(np.asarray(a, float), np.asarray(b, float)) for a, b in pairs]))


def improvement_estimate(
    x: Scores, y: Scores, rng: np.random.Generator, reps: int = 2000, confidence: float = 0.95
) -> Estimate:
    """Probability of improvement with a stratified bootstrap of both methods' runs, drawn
    independently (rliable's ``StratifiedIndependentBootstrap``)."""
    per_task = []
    for a, b in zip(x, y, strict=True):
        a, b = np.asarray(a, float), np.asarray(b, float)
        ra = a[rng.integers(0, len(a), size=(reps, len(a)))]
        rb = b[rng.integers(0, len(b), size=(reps, len(b)))]
        per_task.append(_pairwise_greater(ra, rb))
    return _interval(probability_of_improvement(x, y), np.mean(per_task, axis=0), confidence)
