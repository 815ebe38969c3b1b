"""Gold queries: queries whose answer the true return knows with a clear margin, mixed into a
round so that each teacher's accuracy can be measured (``feedback.gold_rate``).

A gold query is asked like any other (same clips, same kind, shown in the same queue), so a
teacher cannot tell it apart; only the learner and the admin know. Its answer is scored by
:func:`gold_score` and, unless ``feedback.gold_trains``, never trained on: a gold answer is a
test of the teacher, and training on it would spend the teacher's time twice.

The margin is relative to the returns at hand, as B-Pref's thresholds are: every two clips of a
gold query differ in true return by at least ``GOLD_SPREAD / (k - 1)`` of the range of returns
among the query pool, so a pair's returns are half that range apart, and a ranking of 4 spans it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from backend.learner.expansion import expand
from backend.learner.feedback import Response

GOLD_SPREAD = 0.5
"""Share of the pool's return range that the clips of a gold query span at least."""


def gold_margin(returns: Sequence[float], clips: int) -> float:
    """The least true-return difference between two clips of a gold query over this pool."""
    return GOLD_SPREAD * (max(returns) - min(returns)) / (clips - 1)


def pick_gold(
    candidates: Sequence[int], returns: Sequence[float], clips: int, rng: np.random.Generator,
    asked: set[tuple[int, ...]],
) -> tuple[int, ...] | None:  # fmt: skip
    """``clips`` of the candidates whose true returns are pairwise at least the gold margin apart,
    in a random order, and not asked together before; None when the pool has no such query (all
    returns alike, as before the robot does anything)."""
    margin = gold_margin(returns, clips)
    if margin <= 0:
        return None
    r = np.asarray(returns, dtype=np.float64)
    if clips == 2 and len(r) <= 500:  # every clear pair not asked yet, one drawn uniformly
        i, j = np.nonzero(np.triu(np.abs(r[:, None] - r[None, :]) >= margin, 1))
        open_ = [(a, b) for a, b in zip(i.tolist(), j.tolist(), strict=True)
                 if tuple(sorted((candidates[a], candidates[b]))) not in asked]  # fmt: skip
        if not open_:
            return None
        a, b = open_[int(rng.integers(len(open_)))]
        return (candidates[a], candidates[b]) if rng.random() < 0.5 else (candidates[b], candidates[a])
    for _ in range(32):  # random greedy tries: the pool is small, a clash is rare
        chosen: list[int] = []
        for k in rng.permutation(len(candidates)):
            if all(abs(r[k] - r[j]) >= margin for j in chosen):
                chosen.append(int(k))
                if len(chosen) == clips:
                    break
        if len(chosen) == clips:
            ids = tuple(candidates[j] for j in chosen)
            if tuple(sorted(ids)) not in asked:
                return ids
    return None


def gold_score(response: Response, returns: Sequence[float]) -> float | None:
    """The share of the query's clip pairs that the response orders as the true returns do (a
    tie or the wrong order is a miss); None for can't tell, which says nothing either way. For a
    pair this is 1 for the right answer and 0 otherwise."""
    comparisons = expand(response, list(range(len(returns))))
    if not comparisons:
        return None
    right = sum((c.target == 1.0) == (returns[c.first] > returns[c.second]) and c.target != 0.5 for c in comparisons)
    return right / len(comparisons)


def fails_gate(scores: Sequence[float], after: int, accuracy: float) -> bool:
    """The gold gate (``feedback.gold_gate_after`` and ``gold_gate_accuracy``): a teacher with at
    least ``after`` scored gold answers whose mean score is below ``accuracy``."""
    return after > 0 and len(scores) >= after and sum(scores) / len(scores) < accuracy
