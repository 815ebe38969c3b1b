"""Any Gymnasium environment (HalfCheetah-v5 and other ids) as a :class:`TaskEnv`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from backend.envs.base import StepResult, TaskEnv


class GymTaskEnv(TaskEnv):
    def __init__(self, env_id: str, seed: int, max_episode_steps: int | None = None) -> None:
        kwargs: dict[str, Any] = {}
        if max_episode_steps is not None:
            kwargs["max_episode_steps"] = max_episode_steps
        self._env = gym.make(env_id, **kwargs)
        space = self._env.action_space
        if not isinstance(space, gym.spaces.Box) or not isinstance(self._env.observation_space, gym.spaces.Box):
            self._env.close()
            raise ValueError(f"{env_id}: only continuous (Box) observation and action spaces are supported")
        self.name = env_id
        self.obs_dim = int(np.prod(self._env.observation_space.shape))
        self.act_dim = int(np.prod(space.shape))
        spec_steps = self._env.spec.max_episode_steps if self._env.spec is not None else None
        self.max_episode_steps = int(max_episode_steps or spec_steps or 1000)
        self._low = space.low.astype(np.float64)
        self._high = space.high.astype(np.float64)
        self._pending_seed: int | None = None
        self.seed(seed)

    @property
    def unwrapped(self) -> Any:
        return self._env.unwrapped

    def native_action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._low.copy(), self._high.copy()

    def seed(self, seed: int) -> None:
        # Gymnasium seeds only through reset(seed=); remember it for the next reset.
        self._pending_seed = int(seed)
        self._env.action_space.seed(int(seed))

    def reset(self) -> np.ndarray:
        obs, _ = self._env.reset(seed=self._pending_seed)
        self._pending_seed = None
        return np.asarray(obs, dtype=np.float64).ravel()

    def step(self, action: np.ndarray) -> StepResult:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        scaled = self._low + (a + 1.0) * 0.5 * (self._high - self._low)
        obs, reward, terminated, truncated, info = self._env.step(scaled)
        return StepResult(
            obs=np.asarray(obs, dtype=np.float64).ravel(),
            reward=float(reward),
            terminated=bool(terminated),
            truncated=bool(truncated),
            success=bool(info.get("success", False)),
        )

    def physics_state(self) -> tuple[np.ndarray, np.ndarray]:
        data = getattr(self._env.unwrapped, "data", None)
        if data is None:
            return np.zeros(0), np.zeros(0)
        return np.array(data.qpos, dtype=np.float64), np.array(data.qvel, dtype=np.float64)

    def get_rng_state(self) -> dict[str, Any]:
        return {
            "np_random": self._env.unwrapped.np_random.bit_generator.state,
            "pending_seed": self._pending_seed,
        }

    def set_rng_state(self, state: dict[str, Any]) -> None:
        self._env.unwrapped.np_random.bit_generator.state = state["np_random"]
        self._pending_seed = state["pending_seed"]

    def close(self) -> None:
        self._env.close()
