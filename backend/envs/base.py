"""The environment interface the learner, the demonstrators and the teachers share."""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class StepResult:
    obs: np.ndarray
    reward: float
    terminated: bool
    """A true terminal state: the critic must not bootstrap through it."""
    truncated: bool
    """The time limit ended the episode: not a terminal state."""
    success: bool


class TaskEnv(abc.ABC):
    """One task. Actions are always in [-1, 1]^d; the env rescales them to its own bounds.

    Reproducibility goes through :meth:`seed` and :meth:`get_rng_state`/:meth:`set_rng_state`
    (never ``reset(seed=)``, which Meta-World ignores).
    """

    name: str
    obs_dim: int
    act_dim: int
    max_episode_steps: int

    @abc.abstractmethod
    def seed(self, seed: int) -> None: ...

    @abc.abstractmethod
    def reset(self) -> np.ndarray: ...

    @abc.abstractmethod
    def step(self, action: np.ndarray) -> StepResult: ...

    @abc.abstractmethod
    def physics_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) of the simulator now, enough to render the frame without re-simulating."""

    @abc.abstractmethod
    def get_rng_state(self) -> dict[str, Any]: ...

    @abc.abstractmethod
    def set_rng_state(self, state: dict[str, Any]) -> None: ...

    @property
    def env_id(self) -> str:
        """The environment's own id outside this project (a Gymnasium or Meta-World id)."""
        return self.name

    def native_action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The environment's own action bounds, which [-1, 1] is rescaled to (as an exported
        policy acts in them)."""
        return -np.ones(self.act_dim), np.ones(self.act_dim)

    def episode_context(self) -> np.ndarray | None:
        """What a reset drew besides the physics state (e.g. object and goal positions placed
        in the model), so that the episode can be re-rendered from its states alone."""
        return None

    def scripted_expert(self) -> ScriptedPolicy | None:
        """A scripted expert for this task, if one exists."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook
        pass


class ScriptedPolicy(abc.ABC):
    """A hand-written policy mapping an observation to an action in [-1, 1]^d."""

    @abc.abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray: ...
