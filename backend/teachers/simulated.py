"""Simulated teachers that judge by the true environment return (B-Pref, Lee et al. 2021b).

One parametrised teacher covers the oracle and the B-Pref profiles and answers every kind of
query (``learner/feedback.py``). For a preference, B-Pref's order:
1. myopic: the return of a trajectory weighs step t by gamma^(T-1-t) (recent steps count more);
2. skip: if the best clip's return is below the ``skip_quantile`` of the returns recently seen,
   the teacher can't tell;
3. equal: if two returns are closer than ``equal_quantile`` in rank among the returns recently
   seen, they are equal;
4. stochastic: P(first) = sigmoid(beta * (R1 - R2) + position_bias); beta = inf is a
   deterministic choice;
5. mistake: the strict label is flipped with probability ``epsilon``.
``backend/teachers/noise_fit.py`` fits beta, epsilon and position_bias back from answers.
A ranking is Plackett-Luce on the judged returns with the same beta (sorting by return plus
Gumbel noise of scale 1/beta), equal neighbours tied as in 3., then each pair of neighbouring
ranks swapped with probability epsilon. A rating bins the judged return, normalised to the
range recently seen, into the 1-5 scale, after the same Gumbel noise; with probability epsilon
a score moves one step.

Thresholds are relative, as B-Pref scales them by the returns seen: quantiles of the judged
returns of the last ``HISTORY`` clips (this query's included), so a preset means the same on
point-reach, whose returns are all negative, as on button-press. With independent clips the
rates follow: a skip teacher can't tell a pair with probability skip_quantile ** 2 (k clips:
** k), an equal teacher ties a pair with probability 2e - e ** 2 (e = equal_quantile).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.learner.config import FeedbackKind
from backend.learner.feedback import (
    RATING_SCALE,
    Answer,
    CantTell,
    Choice,
    PreferenceResponse,
    Query,
    RankingResponse,
    RatingResponse,
    Response,
)
from backend.learner.trajectory import Trajectory

HISTORY = 200
"""Judged returns the relative thresholds are taken from."""


@dataclass(frozen=True)
class TeacherParams:
    beta: float = math.inf
    """Rationality of the Bradley-Terry / Plackett-Luce choice; inf always orders by return."""
    gamma: float = 1.0
    """Myopic discount on older steps."""
    epsilon: float = 0.0
    """Probability of a mistake: a flipped preference, a swap of neighbouring ranks, a rating
    one step off."""
    skip_quantile: float = 0.0
    """Can't tell when the best clip's return is below this quantile of the returns seen."""
    equal_quantile: float = 0.0
    """Two returns are equal when their ranks among the returns seen differ by less than this."""
    position_bias: float = 0.0
    """Log-odds added in favour of the first (left) clip of a preference, and to the first
    clip's utility in a ranking; needs a finite beta."""

    def __post_init__(self) -> None:
        checks = {
            "beta": (self.beta > 0, "> 0 (inf: always by return)"),
            "gamma": (0 < self.gamma <= 1, "in (0, 1]"),
            "epsilon": (0 <= self.epsilon <= 0.5, "in [0, 0.5]"),
            "skip_quantile": (0 <= self.skip_quantile < 1, "in [0, 1)"),
            "equal_quantile": (0 <= self.equal_quantile < 1, "in [0, 1)"),
            "position_bias": (abs(self.position_bias) <= 10, "in [-10, 10]"),
        }
        for name, (ok, allowed) in checks.items():
            if not ok:  # NaN fails every comparison, so it lands here too
                raise ValueError(f"{name} must be {allowed}, got {getattr(self, name)}")
        if self.position_bias and math.isinf(self.beta):
            raise ValueError("position_bias needs a finite beta (a teacher with beta = inf always goes by return)")


TEACHER_PRESETS: dict[str, TeacherParams] = {
    "oracle": TeacherParams(),
    "stochastic": TeacherParams(beta=1.0),
    "myopic": TeacherParams(gamma=0.9),
    "mistake": TeacherParams(epsilon=0.1),
    "skip": TeacherParams(skip_quantile=0.3),
    "equal": TeacherParams(equal_quantile=0.05),
}
"""Rates for independent clips: mistake flips 10 % of strict preferences; skip can't tell 9 %
of pairs (0.3 ** 2) and 0.8 % of 4-clip queries; equal ties 9.75 % of pairs."""


class SimulatedTeacher:
    """Answers every query at once, from the true rewards stored with the trajectories."""

    def __init__(self, params: TeacherParams, seed: int) -> None:
        self.params = params
        self.rng = np.random.default_rng(seed)
        self._answers: list[Answer] = []
        self.asked = 0
        self.seen: deque[float] = deque(maxlen=HISTORY)
        """Judged returns of the clips recently shown: the scale of the relative thresholds."""

    def judged_return(self, traj: Trajectory) -> float:
        return self.judged_rewards(traj.rewards)

    def judged_rewards(self, r: np.ndarray) -> float:
        """The (myopically discounted) return of per-step rewards ``r``."""
        if self.params.gamma == 1.0:
            return float(r.sum())
        weights = self.params.gamma ** np.arange(len(r) - 1, -1, -1, dtype=np.float64)
        return float((weights * r).sum())

    # ----- relative thresholds ------------------------------------------------------------
    def _rank(self, r: float) -> float:
        """The mid-rank quantile of ``r`` among the returns seen, in [0, 1]."""
        seen = np.fromiter(self.seen, dtype=np.float64)
        return float(((seen < r).sum() + 0.5 * (seen == r).sum()) / max(len(seen), 1))

    def _skips(self, returns: Sequence[float]) -> bool:
        q = self.params.skip_quantile
        return q > 0 and self._rank(max(returns)) < q

    def _equal(self, r1: float, r2: float) -> bool:
        e = self.params.equal_quantile
        return r1 == r2 or (e > 0 and abs(self._rank(r1) - self._rank(r2)) < e)

    def _mistake(self) -> bool:
        return self.params.epsilon > 0 and bool(self.rng.random() < self.params.epsilon)

    def _perturbed(self, returns: Sequence[float]) -> np.ndarray:
        r = np.asarray(returns, dtype=np.float64)
        if math.isinf(self.params.beta):
            return r
        return r + self.rng.gumbel(0.0, 1.0 / self.params.beta, size=len(r))

    # ----- responses ----------------------------------------------------------------------
    def respond(self, kind: FeedbackKind, returns: Sequence[float]) -> Response:
        """The response to a query whose clips have these judged returns."""
        self.seen.extend(returns)
        if self._skips(returns):
            return CantTell()
        if kind is FeedbackKind.PREFERENCE:
            return self._prefer(returns[0], returns[1])
        if kind is FeedbackKind.RANKING:
            return self._rank_clips(returns)
        return self._rate(returns)

    def _prefer(self, r1: float, r2: float) -> Response:
        p = self.params
        if self._equal(r1, r2):
            return PreferenceResponse(Choice.EQUAL)
        if math.isinf(p.beta):
            first_better = r1 > r2
        else:
            z = float(np.clip(p.beta * (r1 - r2) + p.position_bias, -500.0, 500.0))
            first_better = bool(self.rng.random() < 1.0 / (1.0 + math.exp(-z)))
        if self._mistake():
            first_better = not first_better
        return PreferenceResponse(Choice.FIRST if first_better else Choice.SECOND)

    def _rank_clips(self, returns: Sequence[float]) -> RankingResponse:
        utility = self._perturbed(returns)
        if self.params.position_bias:  # Plackett-Luce utility beta R + bias for the first clip
            utility[0] += self.params.position_bias / self.params.beta
        order = [int(i) for i in np.argsort(-utility, kind="stable")]
        tiers: list[list[int]] = []
        for pos in order:
            if tiers and self._equal(returns[tiers[-1][-1]], returns[pos]):
                tiers[-1].append(pos)
            else:
                tiers.append([pos])
        for i in range(len(tiers) - 1):
            if self._mistake():
                tiers[i], tiers[i + 1] = tiers[i + 1], tiers[i]
        return RankingResponse(tuple(tuple(t) for t in tiers))

    def _rate(self, returns: Sequence[float]) -> RatingResponse:
        lo, hi = min(self.seen), max(self.seen)
        x = (self._perturbed(returns) - lo) / (hi - lo) if hi > lo else np.full(len(returns), 0.5)
        levels = len(RATING_SCALE)
        scores = np.clip(np.floor(x * levels).astype(int) + 1, 1, levels)
        for i in range(len(scores)):
            if self._mistake():
                scores[i] = int(np.clip(scores[i] + (1 if self.rng.random() < 0.5 else -1), 1, levels))
        return RatingResponse(tuple(int(s) for s in scores))

    def submit_queries(self, queries: Sequence[Query]) -> None:
        for q in queries:
            self._answers.append(
                Answer(q.query_id, self.respond(q.kind, [self.judged_return(t) for t in q.trajectories]))
            )
        self.asked += len(queries)

    def collect_answers(self) -> list[Answer]:
        out, self._answers = self._answers, []
        return out

    def collect_demonstrations(self) -> list[Trajectory]:
        return []

    def state_dict(self) -> dict[str, Any]:
        return {
            "rng": self.rng.bit_generator.state,
            "answers": self._answers,
            "asked": self.asked,
            "seen": list(self.seen),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self._answers = list(state["answers"])
        self.asked = int(state["asked"])
        self.seen = deque(state.get("seen", []), maxlen=HISTORY)


def make_teacher(name: str, seed: int, params: TeacherParams | None = None, **overrides: float) -> SimulatedTeacher:
    """The preset ``name`` (or ``params``), with any of its fields overridden; a bad value raises
    ValueError naming the field."""
    if name not in TEACHER_PRESETS:
        raise ValueError(f"unknown teacher {name!r}; known: {', '.join(TEACHER_PRESETS)}")
    return SimulatedTeacher(dataclasses.replace(params or TEACHER_PRESETS[name], **overrides), seed)
