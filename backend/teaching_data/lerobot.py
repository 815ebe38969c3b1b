"""The ``lerobot`` export: the LeRobot dataset v3.0 layout (what lerobot 0.4.x reads), written with
pyarrow because the ``lerobot`` package pins a torch older than this project's::

    meta/info.json                               codebase_version v3.0, fps, features, paths
    meta/stats.json                              min, max, mean, std, count of each numeric feature
    meta/tasks.parquet                           the task string (the index) and its task_index
    meta/episodes/chunk-000/file-000.parquet     one row per episode: length, its rows in data/
    data/chunk-000/file-000.parquet              one row per frame: observation.state, action,
                                                 next.reward, next.done, timestamp, frame_index,
                                                 episode_index, index, task_index

    videos/observation.images.main/chunk-000/file-000.mp4   with ``videos``: every episode
                                                 rendered (MuJoCo, off-screen), one frame per step

A LeRobot video feature must cover every episode, and the service renders clips only of the
episodes a teacher is shown (and at fewer frames than steps), so the videos are rendered at
export time, when asked (``ailp export --format lerobot --videos``); without them the layout
holds no ``videos/`` (``info.json`` says so).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backend.teaching_data.records import TeachingData

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
DEFAULT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
"""The index columns every LeRobot dataset has."""


def _feature(dtype: str, width: int) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [width], "names": None}


def features(obs_dim: int, act_dim: int) -> dict[str, dict[str, Any]]:
    return {
        "observation.state": _feature("float32", obs_dim),
        "action": _feature("float32", act_dim),
        "next.reward": _feature("float32", 1),
        "next.done": _feature("bool", 1),
        "timestamp": _feature("float32", 1),
        "frame_index": _feature("int64", 1),
        "episode_index": _feature("int64", 1),
        "index": _feature("int64", 1),
        "task_index": _feature("int64", 1),
    }


class _Stats:
    """Running min, max, sum and sum of squares of one feature (the export streams)."""

    def __init__(self) -> None:
        self.n = 0
        self.lo: np.ndarray | None = None
        self.hi: np.ndarray | None = None
        self.s = 0.0
        self.ss = 0.0

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
        lo, hi = x.min(axis=0), x.max(axis=0)
        self.lo = lo if self.lo is None else np.minimum(self.lo, lo)
        self.hi = hi if self.hi is None else np.maximum(self.hi, hi)
        self.s = self.s + x.sum(axis=0)
        self.ss = self.ss + (x * x).sum(axis=0)
        self.n += len(x)

    def out(self) -> dict[str, list[float] | list[int]]:
        assert self.lo is not None and self.hi is not None
        mean = np.asarray(self.s) / self.n
        std = np.sqrt(np.maximum(np.asarray(self.ss) / self.n - mean * mean, 0.0))
        return {"min": self.lo.tolist(), "max": self.hi.tolist(), "mean": mean.tolist(), "std": std.tolist(),
                "count": [self.n]}  # fmt: skip


def _tasks_table(task: str) -> pa.Table:
    # LeRobot reads this with pandas, the task string as the frame's index: the pandas metadata
    # that pandas itself would write says which column that is.
    table = pa.table({"task_index": pa.array([0], pa.int64()), "task": pa.array([task])})
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }  # fmt: skip
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


VIDEO_KEY = "observation.images.main"


class _Video:
    """One MP4 of every episode's frames in a row (H.264, yuv420p), one frame per step."""

    def __init__(self, task: str, path: Path, width: int, height: int, fps: int) -> None:
        import shutil
        import subprocess

        from backend.render.frames import make_frame_renderer

        ffmpeg = shutil.which("ffmpeg")
        if ffmpeg is None:
            raise RuntimeError("ffmpeg is not installed (scripts/setup.sh installs it)")
        self.renderer = make_frame_renderer(task, width, height)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            [ffmpeg, "-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
             "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", "-c:v", "libx264", "-preset", "veryfast",
             "-pix_fmt", "yuv420p", "-g", "2", str(path)],
            stdin=subprocess.PIPE, stderr=subprocess.PIPE,
        )  # fmt: skip
        self.frames = 0

    def add(self, traj: Any) -> tuple[int, int]:
        """Its frames: the state before each step (the last state, after the last action, is no row)."""
        assert self.proc.stdin is not None
        start = self.frames
        for i, frame in enumerate(self.renderer.frames(traj, 1)):
            if i < len(traj):
                self.proc.stdin.write(frame.tobytes())
                self.frames += 1
        return start, self.frames

    def close(self, ok: bool) -> None:
        self.renderer.close()
        if not ok:
            self.proc.kill()
            self.proc.wait()
            return
        _, err = self.proc.communicate()
        if self.proc.returncode != 0:
            raise RuntimeError(f"ffmpeg failed: {err.decode(errors='replace').strip()}")


def write_lerobot(
    data: TeachingData, out: Path, videos: bool = False, width: int = 320, height: int = 240
) -> dict[str, Any]:
    """``videos``: render every episode into ``videos/`` (MuJoCo's GL backend chosen first)."""
    info = data.info
    feats: dict[str, dict[str, Any]] = features(info.obs_dim, info.act_dim)
    video = None
    if videos:
        feats[VIDEO_KEY] = {
            "dtype": "video", "shape": [height, width, 3], "names": ["height", "width", "channels"],
            "info": {"video.height": height, "video.width": width, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                     "video.is_depth_map": False, "video.fps": info.fps, "video.channels": 3, "has_audio": False},
        }  # fmt: skip
        video = _Video(info.task, out / VIDEO_PATH.format(video_key=VIDEO_KEY, chunk_index=0, file_index=0),
                       width, height, info.fps)  # fmt: skip
    schema = pa.schema(
        [
            ("observation.state", pa.list_(pa.float32(), info.obs_dim)),
            ("action", pa.list_(pa.float32(), info.act_dim)),
            ("next.reward", pa.float32()),
            ("next.done", pa.bool_()),
            ("timestamp", pa.float32()),
            ("frame_index", pa.int64()),
            ("episode_index", pa.int64()),
            ("index", pa.int64()),
            ("task_index", pa.int64()),
        ]
    )
    (out / "data" / "chunk-000").mkdir(parents=True, exist_ok=True)
    (out / "meta" / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
    stats = {k: _Stats() for k in features(info.obs_dim, info.act_dim)}
    episodes: list[dict[str, Any]] = []
    frames = 0
    writer = pq.ParquetWriter(out / "data" / "chunk-000" / "file-000.parquet", schema, compression="zstd")
    ok = False
    try:
        for ep in data.episodes():
            t, n = ep.trajectory, len(ep.trajectory)
            done = np.zeros(n, dtype=bool)
            done[-1] = True
            cols = {
                "observation.state": t.obs.astype(np.float32),
                "action": t.actions.astype(np.float32),
                "next.reward": t.rewards.astype(np.float32),
                "next.done": done,
                "timestamp": (np.arange(n) / info.fps).astype(np.float32),
                "frame_index": np.arange(n, dtype=np.int64),
                "episode_index": np.full(n, ep.info.index, dtype=np.int64),
                "index": np.arange(frames, frames + n, dtype=np.int64),
                "task_index": np.zeros(n, dtype=np.int64),
            }
            arrays = [
                pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1]) if v.ndim == 2 else pa.array(v)
                for v in cols.values()
            ]
            writer.write_table(pa.Table.from_arrays(arrays, schema=schema))
            for k, v in cols.items():
                stats[k].add(v)
            shown: dict[str, Any] = {}
            if video is not None:
                first, last = video.add(t)
                key = f"videos/{VIDEO_KEY}"
                shown = {f"{key}/chunk_index": 0, f"{key}/file_index": 0,
                         f"{key}/from_timestamp": first / info.fps, f"{key}/to_timestamp": last / info.fps}  # fmt: skip
            episodes.append({
                **shown,
                "episode_index": ep.info.index, "tasks": [info.task], "length": n,
                "data/chunk_index": 0, "data/file_index": 0,
                "dataset_from_index": frames, "dataset_to_index": frames + n,
                "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                "source": ep.info.source.value, "success": ep.info.success,
            })  # fmt: skip
            frames += n
        ok = True
    finally:
        writer.close()
        if video is not None:
            video.close(ok)
    pq.write_table(pa.Table.from_pylist(episodes), out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    pq.write_table(_tasks_table(info.task), out / "meta" / "tasks.parquet")
    meta = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": info.env_id,
        "total_episodes": len(episodes),
        "total_frames": frames,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": info.fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if videos else None,
        "features": feats,
        "ailp_teach": {"task": info.task, "method": info.method, "source": info.source,
                       "videos": f"{VIDEO_KEY}: every episode, rendered at export" if videos else
                                 "none (ailp export --format lerobot --videos renders them)"},
    }  # fmt: skip
    (out / "meta" / "info.json").write_text(json.dumps(meta, indent=2) + "\n")
    stats_out = {k: s.out() for k, s in stats.items() if s.n}
    (out / "meta" / "stats.json").write_text(json.dumps(stats_out, indent=2) + "\n")
    return {"episodes": len(episodes), "frames": frames, "codebase_version": CODEBASE_VERSION,
            "videos": video.frames if video is not None else 0}  # fmt: skip
