"""Why the learner asked a query: what it predicts and what made the query worth asking.

Made when the query is asked, from the reward model of that moment, and kept with the query, so
showing it costs no model call later:
- per clip, the learner's reward at each step (AILP and AIRL: -phi(s, a); the PEBBLE family:
  the ensemble's mean, with the members' standard deviation as its spread);
- its predicted answer: P(first is better) for a pair, and the predicted order of the clips;
- the selection rule and the query's value under it (entropy or disagreement, summed over the
  query's pairs; none for uniform selection).

A gold query (``gold.py``) is explained like any other, with the value the run's own rule gives
it, so that an explanation never tells a gold query apart.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

from backend.learner.query import ScoreFn, pair_probabilities

StepRewardFn = Callable[[Sequence[int]], list[tuple[np.ndarray, np.ndarray | None]]]
"""Per trajectory id: its per-step learned reward, and the spread of an ensemble's members (or
None for one model)."""

EXPLANATION_VERSION = 1
MAX_POINTS = 500
"""Steps kept per clip: longer clips are thinned evenly (Meta-World's episodes are 500 steps)."""


@dataclass(frozen=True)
class QueryExplanation:
    rewards: tuple[tuple[float, ...], ...]
    """Per clip, in the query's order: the learned reward at each step."""
    spread: tuple[tuple[float, ...], ...] | None
    """Per clip: the ensemble members' standard deviation at each step; None for one model."""
    p_first: float | None
    """A pair: the predicted probability that the first (left) clip is better."""
    order: tuple[int, ...]
    """Clip positions from predicted best to worst."""
    selection: str
    """The rule that chose the query: entropy, disagreement or uniform."""
    score: float | None
    """The query's value under that rule (nats of entropy, or the std of P, summed over its
    pairs); None for uniform."""


def _thin(x: np.ndarray) -> tuple[float, ...]:
    if len(x) > MAX_POINTS:
        x = x[np.linspace(0, len(x) - 1, MAX_POINTS).round().astype(int)]
    return tuple(float(f"{v:.4g}") for v in x)


def explain(
    ids: Sequence[int], scores: ScoreFn, step_rewards: StepRewardFn, selection: str,
    value: Callable[[np.ndarray], np.ndarray] | None,
) -> QueryExplanation:  # fmt: skip
    """The explanation of the query of trajectories ``ids`` (in its order). ``value`` maps the
    (members, pairs) probabilities to each pair's value (the selector's), None for uniform."""
    ids = list(ids)
    per_step = step_rewards(ids)
    pairs = list(combinations(ids, 2))
    p = pair_probabilities(ids, pairs, scores)  # (members, pairs), each pair in query order
    r = np.atleast_2d(scores(sorted(set(ids))))
    col = {tid: k for k, tid in enumerate(sorted(set(ids)))}
    mean_return = r.mean(0)[[col[i] for i in ids]]
    order = tuple(int(i) for i in np.argsort(-mean_return, kind="stable"))
    spreads = [s for _, s in per_step]
    return QueryExplanation(
        rewards=tuple(_thin(m) for m, _ in per_step),
        spread=None if any(s is None for s in spreads) else tuple(_thin(s) for s in spreads if s is not None),
        p_first=float(p.mean(0)[0]) if len(ids) == 2 else None,
        order=order,
        selection=selection,
        score=None if value is None else float(value(p).sum()),
    )


def explanation_to_json(e: QueryExplanation) -> dict[str, Any]:
    return {
        "version": EXPLANATION_VERSION,
        "rewards": [list(r) for r in e.rewards],
        "spread": None if e.spread is None else [list(s) for s in e.spread],
        "p_first": e.p_first,
        "order": list(e.order),
        "selection": e.selection,
        "score": e.score,
    }


def explanation_from_json(v: Mapping[str, Any]) -> QueryExplanation:
    return QueryExplanation(
        rewards=tuple(tuple(float(x) for x in r) for r in v["rewards"]),
        spread=None if v.get("spread") is None else tuple(tuple(float(x) for x in s) for s in v["spread"]),
        p_first=None if v.get("p_first") is None else float(v["p_first"]),
        order=tuple(int(i) for i in v["order"]),
        selection=str(v["selection"]),
        score=None if v.get("score") is None else float(v["score"]),
    )
