"""Expert and imperfect demonstrators.

The imperfect demonstrator is the scripted expert degraded per step: with probability ``p`` its
action is replaced by a uniform random one, and Gaussian noise of std ``sigma`` is added to every
action. ``DEGRADATION`` holds, per task, settings measured (``bench/demos.py``) to give a mean
success below 50 % and a mean return well below the expert's; ``stats.json`` records both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from backend.envs import make_env
from backend.envs.base import ScriptedPolicy, TaskEnv
from backend.learner.config import DemoKind
from backend.learner.rollout import rollout
from backend.learner.trajectory import Trajectory


class DemoError(ValueError):
    pass


@dataclass(frozen=True)
class Degradation:
    p_random: float
    """Probability that a step's action is uniform random."""
    sigma: float
    """Std of Gaussian noise added to every action."""


DEFAULT_DEGRADATION = Degradation(p_random=0.75, sigma=1.0)
DEGRADATION: dict[str, Degradation] = {
    "drawer-close": Degradation(p_random=0.9, sigma=1.0),
    "door-close": Degradation(p_random=0.85, sigma=1.0),
}


class DegradedExpert(ScriptedPolicy):
    def __init__(self, expert: ScriptedPolicy, degradation: Degradation, rng: np.random.Generator) -> None:
        self.expert = expert
        self.degradation = degradation
        self.rng = rng

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = self.expert.act(obs)
        if self.rng.random() < self.degradation.p_random:
            a = self.rng.uniform(-1.0, 1.0, size=a.shape)
        a = a + self.degradation.sigma * self.rng.standard_normal(a.shape)
        return np.clip(a, -1.0, 1.0)


def demonstrator(env: TaskEnv, kind: DemoKind, rng: np.random.Generator) -> Callable[[np.ndarray], np.ndarray]:
    expert = env.scripted_expert()
    if expert is None:
        raise DemoError(f"task {env.name} has no scripted expert: pass demonstrations with --demo-file")
    if kind is DemoKind.EXPERT:
        return expert.act
    return DegradedExpert(expert, DEGRADATION.get(env.name, DEFAULT_DEGRADATION), rng).act


def generate_demos(task: str, kind: DemoKind, n: int, seed: int) -> list[Trajectory]:
    """``n`` demonstrations on their own environment instance, reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    env = make_env(task, seed=int(rng.integers(2**31)))
    try:
        policy = demonstrator(env, kind, rng)
        return [rollout(env, policy) for _ in range(n)]
    finally:
        env.close()
