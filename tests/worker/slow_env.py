"""A Gymnasium task whose episodes take longer than a worker's stale-claim timeout: what one
pre-training episode of a Meta-World run looks like on a loaded 2-core machine."""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np

SLOW_TASK = "AilpTestSlowReach-v0"
STEP_SECONDS = 0.2
EPISODE_STEPS = 12
"""2.4 s per episode."""


class SlowReach(gym.Env[np.ndarray, np.ndarray]):
    observation_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._pos = np.zeros(2)
        self._goal = self.np_random.uniform(-0.5, 0.5, 2)
        return np.concatenate([self._pos, self._goal]), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        time.sleep(STEP_SECONDS)
        self._pos = np.clip(self._pos + 0.1 * np.asarray(action), -1.0, 1.0)
        dist = float(np.linalg.norm(self._pos - self._goal))
        return np.concatenate([self._pos, self._goal]), -dist, False, False, {"success": dist < 0.1}


def register() -> None:
    if SLOW_TASK not in gym.registry:
        gym.register(SLOW_TASK, entry_point=SlowReach, max_episode_steps=EPISODE_STEPS)
