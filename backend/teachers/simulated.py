"""Simulated teachers that judge by the true environment return (B-Pref, Lee et al. 2021b).

One parametrised teacher covers the oracle and the B-Pref profiles, applied in B-Pref's order:
1. myopic: the return of a trajectory weighs step t by gamma^(T-1-t) (recent steps count more);
2. skip: if neither trajectory's return exceeds ``skip_threshold``, the teacher skips;
3. equal: if the returns differ by less than ``equal_threshold``, the label is EQUAL;
4. stochastic: P(first) = sigmoid(beta * (R1 - R2)); beta = inf is a deterministic choice;
5. mistake: the strict label is flipped with probability ``epsilon``.
The oracle is beta = inf, gamma = 1, and no skip, equal or mistakes. Thresholds are in units of
(discounted) return; B-Pref expresses them relative to the returns seen, which the presets
mimic by being small fractions of typical returns and which a config can set per task.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.learner.feedback import Answer, Label, Query
from backend.learner.trajectory import Trajectory


@dataclass(frozen=True)
class TeacherParams:
    beta: float = math.inf
    """Rationality of the Bradley-Terry choice; inf always picks the higher return."""
    gamma: float = 1.0
    """Myopic discount on older steps."""
    epsilon: float = 0.0
    """Probability of flipping a strict label."""
    skip_threshold: float = -math.inf
    """Skip when both returns are at most this."""
    equal_threshold: float = 0.0
    """Answer EQUAL when the returns differ by less than this."""


TEACHER_PRESETS: dict[str, TeacherParams] = {
    "oracle": TeacherParams(),
    "stochastic": TeacherParams(beta=1.0),
    "myopic": TeacherParams(gamma=0.9),
    "mistake": TeacherParams(epsilon=0.1),
    "skip": TeacherParams(skip_threshold=50.0),
    "equal": TeacherParams(equal_threshold=10.0),
}


class SimulatedTeacher:
    """Answers every query at once, from the true rewards stored with the trajectories."""

    def __init__(self, params: TeacherParams, seed: int) -> None:
        self.params = params
        self.rng = np.random.default_rng(seed)
        self._answers: list[Answer] = []
        self.asked = 0

    def judged_return(self, traj: Trajectory) -> float:
        return self.judged_rewards(traj.rewards)

    def judged_rewards(self, r: np.ndarray) -> float:
        """The (myopically discounted) return of per-step rewards ``r``."""
        if self.params.gamma == 1.0:
            return float(r.sum())
        weights = self.params.gamma ** np.arange(len(r) - 1, -1, -1, dtype=np.float64)
        return float((weights * r).sum())

    def label(self, first: Trajectory, second: Trajectory) -> Label:
        return self.label_returns(self.judged_return(first), self.judged_return(second))

    def label_returns(self, r1: float, r2: float) -> Label:
        """The label for two (already discounted, if myopic) returns."""
        p = self.params
        if max(r1, r2) <= p.skip_threshold:
            return Label.SKIP
        if abs(r1 - r2) < p.equal_threshold or r1 == r2:
            return Label.EQUAL
        if math.isinf(p.beta):
            first_better = r1 > r2
        else:
            z = float(np.clip(p.beta * (r1 - r2), -500.0, 500.0))
            first_better = bool(self.rng.random() < 1.0 / (1.0 + math.exp(-z)))
        if p.epsilon > 0 and self.rng.random() < p.epsilon:
            first_better = not first_better
        return Label.FIRST if first_better else Label.SECOND

    def submit_queries(self, queries: Sequence[Query]) -> None:
        for q in queries:
            self._answers.append(Answer(q.query_id, self.label(q.first, q.second)))
        self.asked += len(queries)

    def collect_answers(self) -> list[Answer]:
        out, self._answers = self._answers, []
        return out

    def collect_demonstrations(self) -> list[Trajectory]:
        return []

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state, "answers": self._answers, "asked": self.asked}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self._answers = list(state["answers"])
        self.asked = int(state["asked"])


def make_teacher(name: str, seed: int, params: TeacherParams | None = None) -> SimulatedTeacher:
    if name not in TEACHER_PRESETS:
        raise ValueError(f"unknown teacher {name!r}; known: {', '.join(TEACHER_PRESETS)}")
    return SimulatedTeacher(params or TEACHER_PRESETS[name], seed)
