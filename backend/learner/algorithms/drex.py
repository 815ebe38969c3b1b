"""D-REX's automatic preferences (Brown et al. 2019): roll out the behaviour-cloned policy with
epsilon-greedy noise at several levels and prefer the rollouts with less noise."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from backend.envs.base import TaskEnv
from backend.learner.feedback import Label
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


def rank_by_noise(levelled: list[tuple[float, int]]) -> list[tuple[int, int, Label]]:
    """Every pair of rollouts (given as (noise level, trajectory id)) from different levels,
    labelled: the one with less noise is better."""
    out = []
    for i, (ei, a) in enumerate(levelled):
        for ej, b in levelled[i + 1 :]:
            if ei != ej:
                out.append((a, b, Label.FIRST if ei < ej else Label.SECOND))
    return out
