"""The curve summaries the report leads with, on curves whose answers are known by hand, and
the performance profile against rliable's."""

from __future__ import annotations

import numpy as np
import pytest
from rliable import library as rly

from backend.grid.stability import (
    Reach,
    area,
    collapsed,
    first_reach,
    performance_profile,
    profile_band,
)


def _curve(*values: float) -> dict[int, float]:
    return dict(enumerate(values))


def test_the_area_is_the_mean_of_every_evaluation_including_the_start() -> None:
    assert area(_curve(0.0, 0.5, 1.0, 0.5), 3) == pytest.approx(0.5)
    assert area(_curve(0.0, 0.5, 1.0, 0.5, 1.0), 3) == pytest.approx(0.5)  # past the budget: not counted
    assert area({0: 0.0, 2: 1.0, 3: 1.0}, 3) is None  # an evaluation missing: no area


def test_a_stable_reach_needs_the_next_two_evaluations_too() -> None:
    swinging = _curve(0.0, 1.0, 0.7, 0.0, 0.9, 1.0, 0.9)
    assert first_reach(swinging, 6) == 1
    assert first_reach(swinging, 6, stable=True) == 4
    assert first_reach(swinging, 5, stable=True) is None  # 4, 5 and 6 needed; the budget ends at 5
    assert first_reach(_curve(0.0, 0.8, 0.89), 2) is None


def test_collapse_is_a_reach_and_then_an_end_below_one_half() -> None:
    assert collapsed(_curve(0.0, 1.0, 1.0, 0.4), 3)
    assert not collapsed(_curve(0.0, 1.0, 1.0, 0.5), 3)  # 0.5 is not below 0.5
    assert not collapsed(_curve(0.0, 0.8, 0.0), 2)  # never reached: nothing to lose
    assert collapsed(_curve(0.0, 1.0, 0.0, 1.0), 2)  # at this budget it ends at 0


def test_the_median_reach_counts_never_as_later_than_any() -> None:
    assert Reach([5000, None, 2500]).median() == 5000
    assert Reach([5000, None, None]).median() is None
    assert str(Reach([2500, 7500, None])) == "7.5k (never: 1/3)"
    assert str(Reach([None])) == "never (never: 1/1)"


def test_the_performance_profile_equals_rliables() -> None:
    rng = np.random.default_rng(3)
    runs = np.round(rng.uniform(0, 1, (5, 3)), 1)  # 5 runs × 3 tasks, with ties at the thresholds
    taus = np.linspace(0, 1, 21)
    theirs, _ = rly.create_performance_profile({"x": runs}, taus, reps=50)
    ours = performance_profile([runs[:, t] for t in range(3)], taus)
    np.testing.assert_allclose(ours, theirs["x"], atol=1e-12)
    point, low, high = profile_band([runs[:, t] for t in range(3)], taus, np.random.default_rng(0), 500)
    assert np.array_equal(point, ours) and np.all(low <= point + 1e-12) and np.all(point <= high + 1e-12)
    assert np.all(np.diff(point) <= 0)  # a distribution's tail: never rises with τ


def test_tasks_with_fewer_runs_weigh_as_much_as_the_others() -> None:
    taus = np.array([0.5])
    # Task 0: one of one run above 0.5; task 1: none of three. Per task 1 and 0: 0.5 (pooled: 0.25).
    assert performance_profile([np.array([1.0]), np.array([0.0, 0.0, 0.0])], taus)[0] == pytest.approx(0.5)
