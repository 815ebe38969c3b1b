"""Recording episodes step by step into :class:`Trajectory` objects."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from backend.envs.base import StepResult, TaskEnv
from backend.learner.trajectory import Trajectory


class TrajectoryRecorder:
    """Accumulates the steps of the episode in progress."""

    def __init__(self, env: TaskEnv, first_obs: np.ndarray) -> None:
        self._env = env
        self._obs: list[np.ndarray] = []
        self._act: list[np.ndarray] = []
        self._next: list[np.ndarray] = []
        self._rew: list[float] = []
        self._succ: list[bool] = []
        self._term: list[bool] = []
        qpos, qvel = env.physics_state()
        self._qpos = [qpos]
        self._qvel = [qvel]
        self._context = env.episode_context()
        self.current_obs = first_obs

    def record(self, action: np.ndarray, result: StepResult) -> None:
        self._obs.append(self.current_obs)
        self._act.append(np.asarray(action, dtype=np.float64))
        self._next.append(result.obs)
        self._rew.append(result.reward)
        self._succ.append(result.success)
        self._term.append(result.terminated)
        qpos, qvel = self._env.physics_state()
        self._qpos.append(qpos)
        self._qvel.append(qvel)
        self.current_obs = result.obs

    def __len__(self) -> int:
        return len(self._act)

    def finish(self) -> Trajectory:
        return Trajectory(
            obs=np.stack(self._obs).astype(np.float32),
            actions=np.stack(self._act).astype(np.float32),
            next_obs=np.stack(self._next).astype(np.float32),
            rewards=np.asarray(self._rew, dtype=np.float64),
            successes=np.asarray(self._succ, dtype=bool),
            terminated=np.asarray(self._term, dtype=bool),
            qpos=np.stack(self._qpos),
            qvel=np.stack(self._qvel),
            task=self._env.name,
            context=self._context,
        )


def rollout(env: TaskEnv, policy: Callable[[np.ndarray], np.ndarray]) -> Trajectory:
    """Run one full episode of ``policy`` from a reset."""
    recorder = TrajectoryRecorder(env, env.reset())
    while True:
        action = policy(recorder.current_obs)
        result = env.step(action)
        recorder.record(action, result)
        if result.terminated or result.truncated:
            return recorder.finish()
