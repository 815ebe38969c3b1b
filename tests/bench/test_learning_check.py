"""bench/learning_check.py's permutation test, against p-values counted by hand."""

from collections.abc import Callable
from types import ModuleType

import pytest


def test_permutation_p_counts_the_splits_at_least_as_extreme(bench_module: Callable[[str], ModuleType]) -> None:
    lc = bench_module("learning_check")
    old, new = [0.0, 1.0, 2.0], [3.0, 4.0, 5.0]
    # Of the C(6, 3) = 20 splits only the observed one puts the three largest in the new group,
    # and only its mirror puts them in the old one.
    assert lc.permutation_p(old, new, "greater") == pytest.approx(1 / 20)
    assert lc.permutation_p(old, new, "two-sided") == pytest.approx(2 / 20)
    assert lc.permutation_p(old, new, "less") == pytest.approx(1.0)
    assert lc.permutation_p(new, old, "less") == pytest.approx(1 / 20)


def test_permutation_p_of_equal_groups_is_one_and_a_wrong_direction_is_refused(
    bench_module: Callable[[str], ModuleType],
) -> None:
    lc = bench_module("learning_check")
    assert lc.permutation_p([1.0, 2.0], [2.0, 1.0]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="alternative"):
        lc.permutation_p([1.0], [2.0], "sideways")
