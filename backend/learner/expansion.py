"""The one expansion of a teacher's response into pairwise comparisons, which every loss reads.

A comparison (first, second, target) says P(first is better than second) = target: 1, 0, or
1/2 for a tie. Both losses (AILP's hinge or sigmoid, PEBBLE's Bradley-Terry) were written for
pairs and stay so; k-clip queries and ratings only change how many comparisons one answer makes:
- a preference: one comparison (equal: target 1/2);
- a ranking of k clips: every pair of clips, k(k-1)/2 comparisons, tied clips at 1/2;
- a rating: every pair of clips within the query (equal scores at 1/2), and every clip against
  each clip rated earlier *in the same round* with a different score. Equal scores across
  queries say nothing (the teacher never saw the two side by side), so they are not compared;
- can't tell: no comparison, whatever the kind. This is the only place that rule is written.
D-REX's noise ranking is a ranking and goes through the same function.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

from backend.learner.feedback import (
    CantTell,
    Choice,
    PreferenceResponse,
    RankingResponse,
    RatingResponse,
    Response,
)


@dataclass(frozen=True)
class Comparison:
    first: int
    """Trajectory id."""
    second: int
    target: float
    """P(first is better than second): 1, 0 or 1/2."""


_CHOICE_TARGET = {Choice.FIRST: 1.0, Choice.SECOND: 0.0, Choice.EQUAL: 0.5}


def _by_grade(ids: Sequence[int], grade: Sequence[float]) -> list[Comparison]:
    """Every pair of ``ids`` in query order; higher grade is better, equal grades tie."""
    out = []
    for i, j in combinations(range(len(ids)), 2):
        if ids[i] == ids[j]:
            continue
        gi, gj = grade[i], grade[j]
        out.append(Comparison(ids[i], ids[j], 1.0 if gi > gj else 0.0 if gi < gj else 0.5))
    return out


def expand(response: Response, ids: Sequence[int], rated_earlier: Sequence[tuple[int, int]] = ()) -> list[Comparison]:
    """The comparisons one response makes about the trajectories ``ids`` (the query's clips in
    their order). ``rated_earlier``: (trajectory id, score) of the clips rated earlier in the
    same round, in other queries (ratings only)."""
    if isinstance(response, CantTell):
        return []
    if isinstance(response, PreferenceResponse):
        return [Comparison(ids[0], ids[1], _CHOICE_TARGET[response.choice])]
    if isinstance(response, RankingResponse):
        tier_of = {pos: t for t, tier in enumerate(response.order) for pos in tier}
        return _by_grade(ids, [-tier_of[pos] for pos in range(len(ids))])
    assert isinstance(response, RatingResponse)
    out = _by_grade(ids, response.scores)
    mine = set(ids)
    for tid, score in zip(ids, response.scores, strict=True):
        for other, other_score in rated_earlier:
            if other not in mine and other_score != score:
                out.append(Comparison(tid, other, 1.0 if score > other_score else 0.0))
    return out


def ranking_by_grade(grades: Sequence[float]) -> RankingResponse:
    """The ranking (best first, equal grades tied) of clips with these grades."""
    levels = sorted(set(grades), reverse=True)
    return RankingResponse(tuple(tuple(p for p, g in enumerate(grades) if g == lv) for lv in levels))
