"""The report's statistics against rliable's on fixed data."""

from __future__ import annotations

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics as rly_metrics

from backend.grid.stats import (
    aggregate_iqm,
    improvement_estimate,
    iqm_estimate,
    probability_of_improvement,
)

RUNS, TASKS = 10, 6


@pytest.fixture(scope="module")
def scores() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    # Success-rate-like scores with ties (multiples of 0.1), as the grid's evaluations give.
    x = np.round(np.clip(rng.normal(0.6, 0.25, (RUNS, TASKS)), 0, 1), 1)
    y = np.round(np.clip(rng.normal(0.45, 0.25, (RUNS, TASKS)), 0, 1), 1)
    return {"x": x, "y": y}


def _per_task(m: np.ndarray) -> list[np.ndarray]:
    return [m[:, t] for t in range(m.shape[1])]


def test_iqm_equals_rliable(scores: dict[str, np.ndarray]) -> None:
    for m in scores.values():
        assert aggregate_iqm(_per_task(m)) == pytest.approx(rly_metrics.aggregate_iqm(m), abs=1e-12)
    odd = np.arange(7 * 3, dtype=float).reshape(7, 3) ** 1.5  # a size that 4 does not divide
    assert aggregate_iqm(_per_task(odd)) == pytest.approx(rly_metrics.aggregate_iqm(odd), abs=1e-9)


def test_probability_of_improvement_equals_rliable(scores: dict[str, np.ndarray]) -> None:
    x, y = scores["x"], scores["y"]
    expected = rly_metrics.probability_of_improvement(x, y)
    assert probability_of_improvement(_per_task(x), _per_task(y)) == pytest.approx(expected, abs=1e-12)
    assert probability_of_improvement(_per_task(x), _per_task(x)) == pytest.approx(0.5)


def test_bootstrap_intervals_match_rliable(scores: dict[str, np.ndarray]) -> None:
    reps = 20_000
    x, y = scores["x"], scores["y"]
    _, ci = rly.get_interval_estimates(
        {"x": x}, lambda s: np.array([rly_metrics.aggregate_iqm(s)]), reps=reps, random_state=np.random.RandomState(0)
    )
    ours = iqm_estimate(_per_task(x), np.random.default_rng(0), reps)
    # Two bootstraps of the same distribution: their percentiles agree to Monte Carlo error.
    assert ours.low == pytest.approx(ci["x"][0, 0], abs=0.015)
    assert ours.high == pytest.approx(ci["x"][1, 0], abs=0.015)
    assert ours.low < ours.value < ours.high

    _, ci_poi = rly.get_interval_estimates(
        {"xy": (x, y)},
        lambda a, b: np.array([rly_metrics.probability_of_improvement(a, b)]),
        reps=4000,
        random_state=np.random.RandomState(0),
    )
    poi = improvement_estimate(_per_task(x), _per_task(y), np.random.default_rng(0), 4000)
    assert poi.low == pytest.approx(ci_poi["xy"][0, 0], abs=0.02)
    assert poi.high == pytest.approx(ci_poi["xy"][1, 0], abs=0.02)


def test_stratified_resampling_keeps_tasks_apart() -> None:
    # Task 0 always scores 0 and task 1 always 1: a stratified bootstrap draws each task's own
    # runs, so every resample's IQM is that of [0, 0, 0, 1, 1, 1] (an unstratified one would vary).
    scores = [np.zeros(3), np.ones(3)]
    e = iqm_estimate(scores, np.random.default_rng(0), 500)
    assert e.value == e.low == e.high == pytest.approx(0.5)


def test_ragged_tasks_are_allowed() -> None:
    # A grid with a missing cell: tasks hold different numbers of runs.
    scores = [np.array([0.2, 0.4, 0.6]), np.array([0.8, 1.0])]
    e = iqm_estimate(scores, np.random.default_rng(1), 1000)
    assert e.value == pytest.approx(np.mean([0.4, 0.6, 0.8]))
    assert 0.2 <= e.low <= e.value <= e.high <= 1.0
