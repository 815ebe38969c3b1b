"""The ``minari`` export: a run's episodes as a Minari dataset (the Farama standard for offline RL
data), written by the real ``minari`` package (hdf5), and its answered queries beside it as
``queries.parquet`` (the hf export's table), because Minari has no field for preferences.

``OUT`` is a Minari datasets root: ``MINARI_DATASETS_PATH=OUT minari.load_dataset(ID)`` reads it,
with ``ID`` = ``ailp-teach/<task>/<run>-v0``. Each episode's ``infos`` hold the success flag and
the MuJoCo state (``qpos``, ``qvel``) at each of its T + 1 observations.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backend.teaching_data.hf import QUERY_SCHEMA, _query_row
from backend.teaching_data.records import DATASET_VERSION, TeachingData

NAMESPACE = "ailp-teach"


def dataset_id(data: TeachingData) -> str:
    name = re.sub(r"[^A-Za-z0-9_]+", "_", data.info.name).strip("_") or "run"
    return f"{NAMESPACE}/{data.info.task}/{name}-v0"


def write_minari(data: TeachingData, out: Path) -> dict[str, Any]:
    import gymnasium as gym
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minari.dataset.minari_storage import MinariStorage
    from minari.namespace import NAMESPACE_METADATA_FILENAME

    info = data.info
    did = dataset_id(data)
    out = out.resolve()  # minari joins the storage's path to itself when it is relative
    out.mkdir(parents=True, exist_ok=True)
    path = out / did / "data"
    obs_space = gym.spaces.Box(-np.inf, np.inf, (info.obs_dim,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (info.act_dim,), np.float32)

    def buffers() -> Iterator[EpisodeBuffer]:
        for ep in data.episodes():
            t = ep.trajectory
            yield EpisodeBuffer(
                seed=ep.info.seed,
                observations=np.concatenate([t.obs[:1], t.next_obs]).astype(np.float32),
                actions=t.actions.astype(np.float32),
                rewards=t.rewards.astype(np.float64),
                terminations=t.terminated.astype(bool),
                truncations=np.r_[np.zeros(len(t) - 1, bool), [not bool(t.terminated[-1])]],
                infos={"success": np.r_[[False], t.successes.astype(bool)], "qpos": t.qpos, "qvel": t.qvel},
            )

    # The namespaces' files as minari.namespace writes them, without pointing the process-wide
    # MINARI_DATASETS_PATH at OUT (the service exports from threads).
    for ns, about in ((NAMESPACE, "Teaching datasets exported by AILP Teach"), (f"{NAMESPACE}/{info.task}", None)):
        meta = out / ns / NAMESPACE_METADATA_FILENAME
        if not meta.exists():
            meta.parent.mkdir(parents=True, exist_ok=True)
            meta.write_text(json.dumps({"description": about} if about else {}))
    path.mkdir(parents=True)
    storage = MinariStorage.new(path, observation_space=obs_space, action_space=act_space, data_format="hdf5")
    storage.update_metadata(
        {
            "dataset_id": did,
            "minari_version": version("minari"),
            "algorithm_name": info.method,
            "author": {"AILP Teach"},
            "description": f"{info.name}: {info.task} ({info.env_id}) taught with {info.method}; "
            f"exported from {info.source}. Preferences: queries.parquet beside this dataset.",
            "requirements": [f"metaworld=={version('metaworld')}", f"mujoco=={version('mujoco')}"],
            "ailp_task": info.task,
            "ailp_env_id": info.env_id,
            "ailp_dataset_version": DATASET_VERSION,
            "metaworld_version": version("metaworld"),
        }
    )
    storage.update_episodes(buffers())
    queries = data.queries()
    pq.write_table(pa.Table.from_pylist([_query_row(q) for q in queries], schema=QUERY_SCHEMA),
                   out / did / "queries.parquet")  # fmt: skip
    return {"dataset_id": did, "episodes": storage.total_episodes, "steps": storage.total_steps,
            "queries": len(queries)}  # fmt: skip
