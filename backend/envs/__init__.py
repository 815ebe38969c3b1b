"""Environments behind one small interface (:class:`TaskEnv`), built by :func:`make_env`."""

from backend.envs.base import StepResult, TaskEnv
from backend.envs.factory import (
    METAWORLD_TASKS,
    TASKS_WITH_EXPERT,
    TOY_TASKS,
    UnknownTaskError,
    available_tasks,
    make_env,
    validate_task,
)

__all__ = [
    "METAWORLD_TASKS",
    "TASKS_WITH_EXPERT",
    "TOY_TASKS",
    "StepResult",
    "TaskEnv",
    "UnknownTaskError",
    "available_tasks",
    "make_env",
    "validate_task",
]
