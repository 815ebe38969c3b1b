"""Choosing which pairs of trajectories to ask the teacher about."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

ScoreFn = Callable[[Sequence[int]], np.ndarray]
"""Per-step mean return estimates R(xi)/T of trajectory ids under the current reward model."""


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


def preference_entropy(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Entropy (nats) of the Bernoulli P(xi1 > xi2) = sigmoid(R(xi1) - R(xi2))."""
    p = 0.5 * (1.0 + np.tanh(0.5 * (r1 - r2)))  # the logistic sigmoid, without overflow
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return np.asarray(-(p * np.log(p) + (1 - p) * np.log(1 - p)))


class EntropySelector:
    """The pairs with the largest entropy of P(xi1 > xi2) under the current estimate."""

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
        ids = sorted(set(candidates))
        r = dict(zip(ids, scores(ids).tolist(), strict=True))
        a = np.array([r[i] for i, _ in pairs])
        b = np.array([r[j] for _, j in pairs])
        ent = preference_entropy(a, b)
        # Random tie-break so that equal-entropy pairs are not always taken in id order.
        order = np.lexsort((rng.random(len(pairs)), -ent))
        return [pairs[k] for k in order[:n]]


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
