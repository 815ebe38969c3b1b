"""A recorded episode: everything needed to learn from it, judge it and render it."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Trajectory:
    """One episode of T steps.

    ``rewards`` are the true environment rewards. The learner never reads them; only a teacher
    (and evaluation metrics) may.
    """

    obs: np.ndarray
    """(T, obs_dim) observation at each step, before the action."""
    actions: np.ndarray
    """(T, act_dim) actions in [-1, 1]."""
    next_obs: np.ndarray
    """(T, obs_dim) observation after each action."""
    rewards: np.ndarray
    """(T,) true environment rewards (teachers only)."""
    successes: np.ndarray
    """(T,) the environment's success flag after each step."""
    terminated: np.ndarray
    """(T,) true terminal flags (time-limit truncation is not terminal)."""
    qpos: np.ndarray
    """(T + 1, nq) MuJoCo qpos before each step and after the last one."""
    qvel: np.ndarray
    """(T + 1, nv) MuJoCo qvel, aligned with ``qpos``."""
    task: str = ""
    context: np.ndarray | None = None
    """The env's :meth:`~backend.envs.base.TaskEnv.episode_context` at reset (for rendering)."""
    traj_id: int = -1
    """Index in the run's trajectory store (-1 for demonstrations and evaluation rollouts)."""
    meta: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @property
    def true_return(self) -> float:
        return float(self.rewards.sum())

    @property
    def success(self) -> bool:
        """An episode is a success if the success flag was set at any step."""
        return bool(self.successes.any())


_ARRAYS = ("obs", "actions", "next_obs", "rewards", "successes", "terminated", "qpos", "qvel")


def save_trajectories(path: Path, trajectories: list[Trajectory], meta: dict[str, str | float]) -> None:
    """Write trajectories as one ``.npz``: each array concatenated over episodes, plus lengths.

    Format (documented for uploads): ``lengths`` (N,) int; ``obs``, ``actions``, ``next_obs``,
    ``rewards``, ``successes``, ``terminated`` with sum(lengths) rows; ``qpos``, ``qvel`` with
    sum(lengths) + N rows (one extra state per episode); ``meta`` a JSON string.
    """
    import json

    if not trajectories:
        raise ValueError("no trajectories to save")
    path.parent.mkdir(parents=True, exist_ok=True)
    payload: dict[str, Any] = {k: np.concatenate([getattr(t, k) for t in trajectories]) for k in _ARRAYS}
    payload["lengths"] = np.array([len(t) for t in trajectories], dtype=np.int64)
    contexts = [getattr(t, "context", None) for t in trajectories]
    if all(c is not None for c in contexts):
        payload["context"] = np.stack([np.asarray(c, dtype=np.float64) for c in contexts])
    payload["meta"] = np.array(json.dumps(meta))
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp.npz")  # own name: concurrent writers (a grid)
    np.savez_compressed(tmp, **payload)
    tmp.replace(path)


def load_trajectories(path: Path) -> tuple[list[Trajectory], dict[str, str | float]]:
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in ("lengths", *_ARRAYS) if k not in data]
        if missing:
            raise ValueError(f"{path}: not a trajectory file (missing arrays: {', '.join(missing)})")
        arrays = {k: data[k] for k in ("lengths", *_ARRAYS, "meta", "context") if k in data}
    return trajectories_from_arrays(arrays, str(path))


def trajectories_from_arrays(
    arrays: dict[str, np.ndarray], source: str = "file"
) -> tuple[list[Trajectory], dict[str, str | float]]:
    """Split the concatenated arrays of the file format into trajectories (and the meta)."""
    import json

    lengths = arrays["lengths"]
    meta = json.loads(str(arrays["meta"])) if "meta" in arrays else {}
    context = arrays.get("context")
    if context is not None and len(context) != len(lengths):
        raise ValueError(f"{source}: context has {len(context)} rows for {len(lengths)} episodes")
    total = int(lengths.sum()) if len(lengths) else 0
    for k in ("obs", "actions", "next_obs", "rewards", "successes", "terminated"):
        if len(arrays[k]) != total:
            raise ValueError(f"{source}: {k} has {len(arrays[k])} rows, lengths sum to {total}")
    for k in ("qpos", "qvel"):
        if len(arrays[k]) != total + len(lengths):
            raise ValueError(f"{source}: {k} has {len(arrays[k])} rows, expected {total + len(lengths)}")
    out: list[Trajectory] = []
    start = 0
    for i, n in enumerate(lengths.tolist()):
        sl = slice(start, start + n)
        sl_state = slice(start + i, start + i + n + 1)
        out.append(
            Trajectory(
                obs=arrays["obs"][sl],
                actions=arrays["actions"][sl],
                next_obs=arrays["next_obs"][sl],
                rewards=arrays["rewards"][sl],
                successes=arrays["successes"][sl].astype(bool),
                terminated=arrays["terminated"][sl].astype(bool),
                qpos=arrays["qpos"][sl_state],
                qvel=arrays["qvel"][sl_state],
                task=str(meta.get("task", "")),
                context=None if context is None else context[i],
            )
        )
        start += n
    return out, meta
