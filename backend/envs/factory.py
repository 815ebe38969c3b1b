"""One factory for every task: Meta-World v3, the toy reacher, and any Gymnasium id."""

from __future__ import annotations

import functools
import warnings

from backend.envs.base import TaskEnv
from backend.envs.metaworld_env import METAWORLD_TASKS, MetaWorldTaskEnv
from backend.envs.point_reach import PointReachEnv

TOY_TASKS: tuple[str, ...] = ("point-reach",)
TASKS_WITH_EXPERT: tuple[str, ...] = (*METAWORLD_TASKS, *TOY_TASKS)
"""Tasks with a scripted expert (demonstrations can be generated; others need uploads)."""


class UnknownTaskError(ValueError):
    pass


def _strip_version(task: str) -> str:
    # Accept "button-press-v3" as well as "button-press".
    return task[: -len("-v3")] if task.endswith("-v3") else task


def validate_task(task: str) -> str:
    """Return the canonical task name, or raise :class:`UnknownTaskError` with the known names."""
    name = _strip_version(task)
    if name in METAWORLD_TASKS or name in TOY_TASKS:
        return name
    import gymnasium as gym

    if task in gym.registry:
        _check_spaces(task)
        return task
    known = ", ".join((*METAWORLD_TASKS, *TOY_TASKS, "HalfCheetah-v5"))
    raise UnknownTaskError(f"unknown task {task!r}; known: {known}, or any registered Gymnasium id")


def _check_spaces(env_id: str) -> None:
    """The learner needs continuous (Box) observations and actions; only making the
    environment tells (a registration does not declare its spaces)."""
    from backend.envs.gym_env import GymTaskEnv

    try:
        GymTaskEnv(env_id, 0).close()
    except ValueError:
        raise
    except Exception as exc:  # a missing optional dependency, a broken registration
        raise UnknownTaskError(f"{env_id}: cannot be created here ({type(exc).__name__}: {exc})"[:300]) from None


@functools.cache
def available_tasks() -> tuple[str, ...]:
    """Every task this machine can train: Meta-World, the toy task, and each registered
    Gymnasium id that can be created here with continuous spaces (HalfCheetah-v5, ...)."""
    import gymnasium as gym

    gym_ids = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for env_id in sorted(gym.registry):
            try:
                _check_spaces(env_id)
            except ValueError:
                continue
            gym_ids.append(env_id)
    return (*METAWORLD_TASKS, *TOY_TASKS, *gym_ids)


def make_env(task: str, seed: int) -> TaskEnv:
    name = validate_task(task)
    if name in METAWORLD_TASKS:
        return MetaWorldTaskEnv(name, seed)
    if name in TOY_TASKS:
        return PointReachEnv(seed)
    from backend.envs.gym_env import GymTaskEnv

    return GymTaskEnv(name, seed)
