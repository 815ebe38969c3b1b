"""Checks of a trajectory file that somebody else wrote (a teacher's upload), before anything
reads it whole: everything the learner relies on, with messages that name the array.

Two steps, both without decompressing more than the declared sizes allow:

1. :func:`inspect_npz` reads the zip directory and each member's ``.npy`` header: only numeric
   arrays, and at most ``max_bytes`` in all once decompressed;
2. :func:`check_arrays` checks the loaded arrays against the task: dimensions, finiteness,
   episode lengths, action range, one extra physics state per episode.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from backend.learner.trajectory import Trajectory, trajectories_from_arrays

STEP_ARRAYS = ("obs", "actions", "next_obs", "rewards", "successes", "terminated")
"""One row per step (sum of lengths rows)."""
STATE_ARRAYS = ("qpos", "qvel")
"""One row per step and one more per episode (the state after its last step)."""
OPTIONAL = ("context", "meta")
ACTION_TOLERANCE = 1e-6
ALLOWED_DTYPES = ("bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
                  "float16", "float32", "float64")  # fmt: skip
"""What the learner converts from (numpy.longdouble and complex numbers it cannot)."""
LEARNER_DTYPES: dict[str, type[np.generic]] = {
    "obs": np.float32,
    "next_obs": np.float32,
    "actions": np.float32,
    "rewards": np.float64,
    "qpos": np.float64,
    "qvel": np.float64,
    "context": np.float64,
}
"""The precision each array is used in: the networks train in float32, returns and physics
states are float64. A file is checked in these, and handed to the learner in them."""
VALUE_LIMIT = 1e6
"""No observation, reward or physics state of a task here comes near this; beyond it, a value
can only overflow the networks (a float32 square of 1e20 is infinite)."""
MAX_EPISODE_STEPS = 10_000_000


class TrajectoryFileError(ValueError):
    """The file cannot be used; the message starts with the array (or ``file``) at fault."""


@dataclass(frozen=True)
class TaskShape:
    """What a task's trajectories must look like."""

    obs_dim: int
    act_dim: int
    nq: int
    """Length of the simulator's qpos (0 for tasks without MuJoCo state)."""
    nv: int


def _npy_header(member: IO[bytes]) -> tuple[tuple[int, ...], np.dtype[Any]]:
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
    else:
        raise ValueError(f"unsupported .npy version {version}")
    return tuple(int(n) for n in shape), dtype


def inspect_npz(path: Path, max_bytes: int) -> None:
    """Refuse a file that is not an ``.npz`` of numeric arrays (plus the ``meta`` string) or
    that would decompress to more than ``max_bytes``, reading only headers."""
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError):
        raise TrajectoryFileError("file: not an .npz archive (a zip of .npy arrays, as numpy.savez writes)") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > 32:
            raise TrajectoryFileError(f"file: {len(infos)} arrays; a trajectory file has at most 11")
        declared = sum(i.file_size for i in infos)
        if declared > max_bytes:
            raise TrajectoryFileError(f"file: decompresses to {declared} bytes, more than the limit of {max_bytes}")
        total = 0
        for info in infos:
            name = info.filename.removesuffix(".npy")
            try:
                with zf.open(info) as member:
                    shape, dtype = _npy_header(member)
            except Exception:
                raise TrajectoryFileError(f"{name[:40]}: not a readable .npy array") from None
            if name == "meta":
                if dtype.kind != "U" or shape != ():
                    raise TrajectoryFileError("meta: must be one JSON string")
            elif dtype.name not in ALLOWED_DTYPES:
                raise TrajectoryFileError(f"{name[:40]}: {_dtype_rule(dtype)}")
            nbytes = math.prod(shape) * dtype.itemsize
            total += nbytes
            if total > max_bytes:
                raise TrajectoryFileError(f"{name[:40]}: the arrays hold more than the limit of {max_bytes} bytes")


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a file that passed :func:`inspect_npz`."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:
        raise TrajectoryFileError(f"file: unreadable ({type(exc).__name__})") from None


def _dtype_rule(dtype: np.dtype[Any]) -> str:
    return f"must be one of {', '.join(ALLOWED_DTYPES)}, not {dtype.name}"


def _rows(name: str, a: np.ndarray, rows: int, dim: int | None) -> None:
    want = (rows,) if dim is None else (rows, dim)
    if a.shape != want:
        unit = "" if dim is None else f", {dim}"
        raise TrajectoryFileError(f"{name}: has shape {a.shape}, expected ({rows}{unit})")


def check_arrays(arrays: dict[str, np.ndarray], shape: TaskShape) -> None:
    """Everything the learner and the renderer rely on, for ``shape``'s task."""
    missing = [k for k in ("lengths", *STEP_ARRAYS, *STATE_ARRAYS) if k not in arrays]
    if missing:
        raise TrajectoryFileError(f"{missing[0]}: missing (a trajectory file has lengths, {', '.join(STEP_ARRAYS)}, "
                                  f"{', '.join(STATE_ARRAYS)})")  # fmt: skip
    unknown = sorted(set(arrays) - {"lengths", *STEP_ARRAYS, *STATE_ARRAYS, *OPTIONAL})
    if unknown:
        raise TrajectoryFileError(f"{unknown[0][:40]}: not an array of the trajectory format")
    for name, a in arrays.items():
        if name != "meta" and a.dtype.name not in ALLOWED_DTYPES:
            raise TrajectoryFileError(f"{name}: {_dtype_rule(a.dtype)}")
        if name != "meta" and a.dtype.kind == "f" and not np.isfinite(a).all():
            raise TrajectoryFileError(f"{name}: holds NaN or infinite values")
        if name in LEARNER_DTYPES and a.size and float(np.abs(a.astype(np.float64)).max()) > VALUE_LIMIT:
            raise TrajectoryFileError(f"{name}: holds values beyond +-{VALUE_LIMIT:g}")
    lengths = arrays["lengths"]
    if lengths.ndim != 1 or lengths.dtype.kind not in "iu" or len(lengths) == 0:
        raise TrajectoryFileError("lengths: must be a non-empty 1-D array of integers (steps per episode)")
    steps = [int(x) for x in lengths.tolist()]  # Python integers: a sum that cannot wrap around
    if any(x <= 0 for x in steps):
        raise TrajectoryFileError("lengths: every episode must have at least one step")
    if any(x > MAX_EPISODE_STEPS for x in steps):
        raise TrajectoryFileError(f"lengths: an episode has at most {MAX_EPISODE_STEPS} steps")
    n, total = len(steps), sum(steps)
    _rows("obs", arrays["obs"], total, shape.obs_dim)
    _rows("next_obs", arrays["next_obs"], total, shape.obs_dim)
    _rows("actions", arrays["actions"], total, shape.act_dim)
    for name in ("rewards", "successes", "terminated"):
        _rows(name, arrays[name], total, None)
    _rows("qpos", arrays["qpos"], total + n, shape.nq)
    _rows("qvel", arrays["qvel"], total + n, shape.nv)
    if (np.abs(arrays["actions"]) > 1.0 + ACTION_TOLERANCE).any():
        raise TrajectoryFileError("actions: must lie in [-1, 1]")
    for name in ("successes", "terminated"):
        if not np.isin(arrays[name], (0, 1)).all():
            raise TrajectoryFileError(f"{name}: must be 0/1 (or booleans)")
    if "context" in arrays:
        c = arrays["context"]
        if c.ndim != 2 or len(c) != n:
            raise TrajectoryFileError(f"context: has shape {c.shape}, expected ({n}, k): one row per episode")
    if "meta" in arrays:
        try:
            meta = json.loads(str(arrays["meta"]))
        except ValueError:
            raise TrajectoryFileError("meta: not a JSON string") from None
        if not isinstance(meta, dict):
            raise TrajectoryFileError("meta: must be a JSON object")


def in_learner_dtypes(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The checked arrays in the precision the learner uses them in (so that what the check
    accepts is, by construction, what the learner reads)."""
    out = dict(arrays)
    for name, dtype in LEARNER_DTYPES.items():
        if name in out:
            out[name] = out[name].astype(dtype)
    for name in ("successes", "terminated"):
        out[name] = out[name].astype(bool)
    out["lengths"] = out["lengths"].astype(np.int64)  # each at most MAX_EPISODE_STEPS: no wrap
    return out


def check_file(path: Path, shape: TaskShape, max_bytes: int) -> list[Trajectory]:
    """Both steps, then the file's trajectories (read once) in the learner's dtypes; raises
    :class:`TrajectoryFileError`."""
    inspect_npz(path, max_bytes)
    arrays = load_npz(path)
    check_arrays(arrays, shape)
    return trajectories_from_arrays(in_learner_dtypes(arrays))[0]


_SHAPES: dict[str, TaskShape] = {}


def shape_of_task(task: str) -> TaskShape:
    """The task's dimensions, from one instance of its environment (cached per process)."""
    if task not in _SHAPES:
        from backend.envs import make_env

        env = make_env(task, 0)
        try:
            env.reset()
            qpos, qvel = env.physics_state()
            _SHAPES[task] = TaskShape(env.obs_dim, env.act_dim, len(qpos), len(qvel))
        finally:
            env.close()
    return _SHAPES[task]
