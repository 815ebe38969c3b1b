"""D-REX's automatic preferences (Brown et al. 2019): roll out the behaviour-cloned policy with
epsilon-greedy noise at several levels and prefer the rollouts with less noise."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from backend.envs.base import TaskEnv
from backend.learner.expansion import Comparison, expand, ranking_by_grade
from backend.learner.rollout import rollout
from backend.learner.trajectory import Trajectory


def noisy_rollouts(
    env: TaskEnv,
    policy: Callable[[np.ndarray], np.ndarray],
    levels: tuple[float, ...],
    per_level: int,
    rng: np.random.Generator,
) -> list[tuple[float, Trajectory]]:
    """``per_level`` episodes at each noise level eps: each step acts uniformly at random with
    probability eps, else as ``policy``."""

    def noisy(eps: float) -> Callable[[np.ndarray], np.ndarray]:
        def act(obs: np.ndarray) -> np.ndarray:
            if rng.random() < eps:
                return rng.uniform(-1.0, 1.0, size=env.act_dim)
            return policy(obs)

        return act

    return [(eps, rollout(env, noisy(eps))) for eps in levels for _ in range(per_level)]


def rank_by_noise(levelled: list[tuple[float, int]]) -> list[Comparison]:
    """The comparisons of rollouts (given as (noise level, trajectory id)) ranked by their noise,
    less noise better: a ranking, expanded as a teacher's is. Rollouts of one level are not
    compared (D-REX orders levels, not the rollouts within one), so its ties are dropped."""
    ranking = ranking_by_grade([-eps for eps, _ in levelled])
    return [c for c in expand(ranking, [tid for _, tid in levelled]) if c.target != 0.5]
