"""Evaluation rollouts: success rate and normalised return (paper section 5)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from backend.envs.base import TaskEnv
from backend.learner.rollout import rollout
from backend.learner.trajectory import Trajectory


def evaluate(
    env: TaskEnv,
    policy: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    expert_return: float | None,
) -> tuple[dict[str, float], list[Trajectory]]:
    """``episodes`` rollouts. Success: the success flag was set at any step. Normalised return:
    return / expert mean return (omitted when no positive expert figure is known: a ratio of
    negative returns would invert the meaning)."""
    trajs = [rollout(env, policy) for _ in range(episodes)]
    returns = np.array([t.true_return for t in trajs])
    metrics = {
        "eval/success": float(np.mean([t.success for t in trajs])),
        "eval/return": float(returns.mean()),
        "eval/return_std": float(returns.std()),
    }
    if expert_return is not None and expert_return > 0:
        metrics["eval/normalized_return"] = float(returns.mean() / expert_return)
    return metrics, trajs
