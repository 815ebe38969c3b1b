"""bench/learning_check.py's permutation test, against p-values counted by hand."""

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest


def _learning_check(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    path = Path(__file__).resolve().parents[2] / "bench/learning_check.py"
    # Run as a script, it finds its sibling modules (results_log) on its own folder's path.
    monkeypatch.syspath_prepend(str(path.parent))
    spec = importlib.util.spec_from_file_location("learning_check", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_permutation_p_counts_the_splits_at_least_as_extreme(monkeypatch: pytest.MonkeyPatch) -> None:
    lc = _learning_check(monkeypatch)
    old, new = [0.0, 1.0, 2.0], [3.0, 4.0, 5.0]
    # Of the C(6, 3) = 20 splits only the observed one puts the three largest in the new group,
    # and only its mirror puts them in the old one.
    assert lc.permutation_p(old, new, "greater") == pytest.approx(1 / 20)
    assert lc.permutation_p(old, new, "two-sided") == pytest.approx(2 / 20)
    assert lc.permutation_p(old, new, "less") == pytest.approx(1.0)
    assert lc.permutation_p(new, old, "less") == pytest.approx(1 / 20)


def test_permutation_p_of_equal_groups_is_one_and_a_wrong_direction_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    lc = _learning_check(monkeypatch)
    assert lc.permutation_p([1.0, 2.0], [2.0, 1.0]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="alternative"):
        lc.permutation_p([1.0], [2.0], "sideways")
