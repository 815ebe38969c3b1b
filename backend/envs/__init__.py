"""Environments behind one small interface (:class:`TaskEnv`), built by :func:`make_env`."""

from backend.envs.base import StepResult, TaskEnv
from backend.envs.factory import METAWORLD_TASKS, TOY_TASKS, UnknownTaskError, make_env, validate_task

__all__ = [
    "METAWORLD_TASKS",
    "TOY_TASKS",
    "StepResult",
    "TaskEnv",
    "UnknownTaskError",
    "make_env",
    "validate_task",
]
