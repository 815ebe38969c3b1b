"""Meta-World v3 tasks with the paper's 250-step episodes and positions re-drawn at every reset."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from backend.envs.base import ScriptedPolicy, StepResult, TaskEnv

# The tasks of the paper (section 5 and appendix D.4) and their scripted experts.
_POLICY_NAMES: dict[str, str] = {
    "button-press": "SawyerButtonPressV3Policy",
    "door-open": "SawyerDoorOpenV3Policy",
    "window-open": "SawyerWindowOpenV3Policy",
    "door-close": "SawyerDoorCloseV3Policy",
    "drawer-close": "SawyerDrawerCloseV3Policy",
    "window-close": "SawyerWindowCloseV3Policy",
    "lever-pull": "SawyerLeverPullV3Policy",
}
METAWORLD_TASKS: tuple[str, ...] = tuple(_POLICY_NAMES)
EPISODE_STEPS = 250


class _MetaWorldExpert(ScriptedPolicy):
    def __init__(self, policy: Any) -> None:
        self._policy = policy

    def act(self, obs: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():
            # The scripted policies warn that their gains exceed the action bounds; we clip.
            warnings.simplefilter("ignore", UserWarning)
            return np.clip(np.asarray(self._policy.get_action(obs), dtype=np.float64), -1.0, 1.0)


class MetaWorldTaskEnv(TaskEnv):
    def __init__(self, task: str, seed: int, max_episode_steps: int = EPISODE_STEPS) -> None:
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

        if task not in _POLICY_NAMES:
            raise ValueError(f"unknown Meta-World task {task!r}")
        self.name = task
        # The goal-observable classes take a seed; the stubs only know the base class.
        env_cls: Any = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{task}-v3-goal-observable"]
        self._env: Any = env_cls(seed=int(seed))
        # Meta-World freezes the object and goal positions after construction; unfreeze them
        # and draw them from the env's own seeded generator so that every reset re-draws them
        # reproducibly.
        self._env._freeze_rand_vec = False
        self._env.seeded_rand_vec = True
        self._env.max_path_length = int(max_episode_steps)
        self.max_episode_steps = int(max_episode_steps)
        self.obs_dim = int(self._env.observation_space.shape[0])
        self.act_dim = int(self._env.action_space.shape[0])
        self._steps = 0
        self.seed(seed)

    @property
    def env_id(self) -> str:
        return f"{self.name}-v3"

    def native_action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        space = self._env.action_space
        return space.low.astype(np.float64), space.high.astype(np.float64)

    @property
    def unwrapped(self) -> Any:
        return self._env

    def seed(self, seed: int) -> None:
        self._env.seed(int(seed))

    def reset(self) -> np.ndarray:
        self._steps = 0
        obs, _ = self._env.reset()
        return np.asarray(obs, dtype=np.float64)

    def step(self, action: np.ndarray) -> StepResult:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self._env.step(a)
        self._steps += 1
        return StepResult(
            obs=np.asarray(obs, dtype=np.float64),
            reward=float(reward),
            terminated=bool(terminated),
            truncated=bool(truncated) or self._steps >= self.max_episode_steps,
            success=bool(info.get("success", False)),
        )

    def physics_state(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self._env.data.qpos, dtype=np.float64), np.array(self._env.data.qvel, dtype=np.float64)

    def episode_context(self) -> np.ndarray:
        # Meta-World writes the drawn object/goal positions into the model, not into qpos.
        return np.array(self._env._last_rand_vec, dtype=np.float64)

    def get_rng_state(self) -> dict[str, Any]:
        return {"np_random": self._env.np_random.bit_generator.state}

    def set_rng_state(self, state: dict[str, Any]) -> None:
        self._env.np_random.bit_generator.state = state["np_random"]

    def scripted_expert(self) -> ScriptedPolicy:
        from metaworld import policies

        return _MetaWorldExpert(getattr(policies, _POLICY_NAMES[self.name])())

    def close(self) -> None:
        self._env.close()
