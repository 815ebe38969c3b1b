"""Our TaskEnv as a gymnasium.Env, for running stable-baselines3 on the same environments."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from backend.envs import TaskEnv


class GymAdapter(gym.Env):  # type: ignore[misc]
    """Our TaskEnv as a gymnasium.Env for stable-baselines3."""

    def __init__(self, env: TaskEnv) -> None:
        self.env = env
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (env.obs_dim,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (env.act_dim,), np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict[str, Any]]:
        return self.env.reset(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        r = self.env.step(action)
        return r.obs, r.reward, r.terminated, r.truncated, {"success": r.success}
