"""Choosing which pairs of trajectories to ask the teacher about."""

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
        asked: set[tuple[int, int]],
    ) -> list[tuple[int, int]]:
        """Up to ``n`` distinct pairs of candidate ids, none of them in ``asked``."""


def _all_pairs(candidates: Sequence[int], asked: set[tuple[int, int]]) -> list[tuple[int, int]]:
    ids = sorted(candidates)
    return [(a, b) for i, a in enumerate(ids) for b in ids[i + 1 :] if (a, b) not in asked]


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
        asked: set[tuple[int, int]],
    ) -> list[tuple[int, int]]:
        pairs = _all_pairs(candidates, asked)
        if not pairs or n <= 0:
            return []
        values = self.value(pair_probabilities(candidates, pairs, scores))
        # Random tie-break so that equal-valued pairs are not always taken in id order.
        order = np.lexsort((rng.random(len(pairs)), -values))
        return [pairs[k] for k in order[:n]]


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
        asked: set[tuple[int, int]],
    ) -> list[tuple[int, int]]:
        pairs = _all_pairs(candidates, asked)
        if not pairs or n <= 0:
            return []
        idx = rng.choice(len(pairs), size=min(n, len(pairs)), replace=False)
        return [pairs[k] for k in idx.tolist()]
