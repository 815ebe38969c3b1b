"""A tiny 2-D reaching task: fast enough for learning tests and service tests on a CPU.

The agent (a point) must reach a goal drawn uniformly at every reset. Observation:
(position, goal). Reward: minus the distance. Success: within ``SUCCESS_RADIUS`` of the goal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from backend.envs.base import ScriptedPolicy, StepResult, TaskEnv

SUCCESS_RADIUS = 0.1
STEP_SIZE = 0.1


class _GreedyReacher(ScriptedPolicy):
    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs[2:4] - obs[0:2]) / STEP_SIZE, -1.0, 1.0)


class PointReachEnv(TaskEnv):
    def __init__(self, seed: int, max_episode_steps: int = 40) -> None:
        self.name = "point-reach"
        self.obs_dim = 4
        self.act_dim = 2
        self.max_episode_steps = int(max_episode_steps)
        self._rng = np.random.default_rng(seed)
        self._pos = np.zeros(2)
        self._goal = np.zeros(2)
        self._vel = np.zeros(2)
        self._steps = 0

    def seed(self, seed: int) -> None:
        self._rng = np.random.default_rng(int(seed))

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._pos, self._goal])

    def reset(self) -> np.ndarray:
        self._pos = self._rng.uniform(-1.0, 1.0, size=2)
        self._goal = self._rng.uniform(-1.0, 1.0, size=2)
        self._vel = np.zeros(2)
        self._steps = 0
        return self._obs()

    def step(self, action: np.ndarray) -> StepResult:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        new_pos = np.clip(self._pos + STEP_SIZE * a, -1.0, 1.0)
        self._vel = new_pos - self._pos
        self._pos = new_pos
        self._steps += 1
        dist = float(np.linalg.norm(self._pos - self._goal))
        return StepResult(
            obs=self._obs(),
            reward=-dist,
            terminated=False,
            truncated=self._steps >= self.max_episode_steps,
            success=dist < SUCCESS_RADIUS,
        )

    def physics_state(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([self._pos, self._goal]), self._vel.copy()

    def get_rng_state(self) -> dict[str, Any]:
        return {"rng": self._rng.bit_generator.state}

    def set_rng_state(self, state: dict[str, Any]) -> None:
        self._rng.bit_generator.state = state["rng"]

    def scripted_expert(self) -> ScriptedPolicy:
        return _GreedyReacher()
