"""Choosing which trajectories to ask the teacher about: pairs, or queries of k clips.

A query of k clips is worth the sum of its pairs' values (entropy or disagreement of
P(xi_i > xi_j)); queries are built greedily: each starts from the most valuable pair not yet
used and adds, one at a time, the clip that adds the most value. For k = 2 that is exactly the
n most valuable pairs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

ScoreFn = Callable[[Sequence[int]], np.ndarray]
"""Return estimates of trajectory ids under the current reward model: shape (ids,) for one
model (AILP: the per-step mean R(xi)/T), or (members, ids) for an ensemble (PEBBLE: each
member's summed return)."""


class QuerySelector(Protocol):
    def select(
        self,
        candidates: Sequence[int],
        n: int,
        scores: ScoreFn,
        rng: np.random.Generator,
        asked: set[tuple[int, ...]],
        k: int = 2,
    ) -> list[tuple[int, ...]]:
        """Up to ``n`` distinct queries of ``k`` candidate ids, none of them (sorted) in ``asked``."""


def _all_pairs(candidates: Sequence[int], asked: set[tuple[int, ...]]) -> list[tuple[int, int]]:
    ids = sorted(candidates)
    return [(a, b) for i, a in enumerate(ids) for b in ids[i + 1 :] if (a, b) not in asked]


def _grow(
    seeds: Sequence[tuple[int, int]],
    value: dict[tuple[int, int], float],
    ids: Sequence[int],
    n: int,
    k: int,
    rng: np.random.Generator,
    asked: set[tuple[int, ...]],
) -> list[tuple[int, ...]]:
    """Queries of ``k`` clips grown greedily from the seed pairs, in their order."""
    out: list[tuple[int, ...]] = []
    used = set(asked)
    for a, b in seeds:
        if len(out) >= n:
            break
        q = [a, b]
        while len(q) < k:
            rest = [c for c in ids if c not in q]
            gain = np.array([sum(value[(min(c, x), max(c, x))] for x in q) for c in rest])
            q.append(rest[int(np.lexsort((rng.random(len(rest)), -gain))[0])])
        key = tuple(sorted(q))
        if key not in used:
            used.add(key)
            out.append(tuple(q))
    return out


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return np.asarray(0.5 * (1.0 + np.tanh(0.5 * x)))  # the logistic sigmoid, without overflow


def _bernoulli_entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return np.asarray(-(p * np.log(p) + (1 - p) * np.log(1 - p)))


def preference_entropy(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Entropy (nats) of the Bernoulli P(xi1 > xi2) = sigmoid(R(xi1) - R(xi2))."""
    return _bernoulli_entropy(_sigmoid(r1 - r2))


def pair_probabilities(candidates: Sequence[int], pairs: list[tuple[int, int]], scores: ScoreFn) -> np.ndarray:
    """(members, pairs) P(xi1 > xi2) = sigmoid(R(xi1) - R(xi2)) under each member's estimate."""
    ids = sorted(set(candidates))
    r = np.atleast_2d(scores(ids))
    col = {tid: k for k, tid in enumerate(ids)}
    diff = r[:, [col[i] for i, _ in pairs]] - r[:, [col[j] for _, j in pairs]]
    return _sigmoid(diff)


class _ByPairValue:
    """Selection of the ``n`` pairs with the largest value of a function of P(xi1 > xi2)."""

    def value(self, p: np.ndarray) -> np.ndarray:
        """(pairs,) from the (members, pairs) probabilities."""
        raise NotImplementedError

    def select(
        self,
        candidates: Sequence[int],
        n: int,
        scores: ScoreFn,
        rng: np.random.Generator,
        asked: set[tuple[int, ...]],
        k: int = 2,
    ) -> list[tuple[int, ...]]:
        ids = sorted(set(candidates))
        pairs = _all_pairs(ids, asked if k == 2 else set())
        if not pairs or n <= 0 or len(ids) < k:
            return []
        values = self.value(pair_probabilities(ids, pairs, scores))
        # Random tie-break so that equal-valued pairs are not always taken in id order.
        order = np.lexsort((rng.random(len(pairs)), -values))
        if k == 2:
            return [pairs[i] for i in order[:n]]
        value = {p: float(v) for p, v in zip(pairs, values, strict=True)}
        return _grow([pairs[i] for i in order], value, ids, n, k, rng, asked)


class EntropySelector(_ByPairValue):
    """The pairs with the largest entropy of P(xi1 > xi2) under the current estimate (the
    ensemble's mean P for an ensemble)."""

    def value(self, p: np.ndarray) -> np.ndarray:
        return _bernoulli_entropy(p.mean(0))


class DisagreementSelector(_ByPairValue):
    """The pairs on which the members of a reward ensemble disagree most: the largest standard
    deviation of P(xi1 > xi2) across members (PEBBLE's disagreement sampling)."""

    def value(self, p: np.ndarray) -> np.ndarray:
        if p.shape[0] < 2:
            raise ValueError("disagreement selection needs a reward ensemble of at least 2 members")
        return np.asarray(p.std(0))


class UniformSelector:
    def select(
        self,
        candidates: Sequence[int],
        n: int,
        scores: ScoreFn,
        rng: np.random.Generator,
        asked: set[tuple[int, ...]],
        k: int = 2,
    ) -> list[tuple[int, ...]]:
        if k > 2:
            return self._subsets(sorted(set(candidates)), n, k, rng, asked)
        pairs = _all_pairs(candidates, asked)
        if not pairs or n <= 0:
            return []
        idx = rng.choice(len(pairs), size=min(n, len(pairs)), replace=False)
        return [pairs[i] for i in idx.tolist()]

    @staticmethod
    def _subsets(
        ids: list[int], n: int, k: int, rng: np.random.Generator, asked: set[tuple[int, ...]]
    ) -> list[tuple[int, ...]]:
        """Up to ``n`` distinct random k-subsets (drawn, not enumerated: C(40, 6) is 3.8 million)."""
        out: list[tuple[int, ...]] = []
        if len(ids) < k:
            return out
        used = set(asked)
        for _ in range(20 * n):
            if len(out) >= n:
                break
            q = tuple(int(ids[i]) for i in rng.choice(len(ids), size=k, replace=False))
            if tuple(sorted(q)) not in used:
                used.add(tuple(sorted(q)))
                out.append(q)
        return out
