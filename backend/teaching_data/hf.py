"""The ``hf`` export: a folder of parquet tables that ``datasets.load_dataset`` and the Hugging
Face Hub read as is, and its reading back (``read_hf``) for a new run to start from.

Layout::

    README.md              the card: YAML ``configs`` naming the three tables, then the run in words
    dataset.json           the card for programs: this layout's version, the task, spaces, settings
    episodes/episodes.parquet   one row per episode (``EPISODE_SCHEMA``)
    steps/steps.parquet         one row per step (``steps_schema``)
    queries/queries.parquet     one row per answered query (``QUERY_SCHEMA``)

Arrays keep the learner's dtypes (observations and actions float32, rewards and MuJoCo states
float64), so an episode read back is the episode written. A step's ``qpos``/``qvel`` are the
state before its action; an episode's state after its last step is ``final_qpos``/``final_qvel``.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backend.learner.config import FeedbackKind
from backend.learner.feedback import (
    RESPONSE_KIND,
    ResponseError,
    check_response,
    response_from_json,
    response_to_json,
)
from backend.learner.trajectory import Trajectory
from backend.teaching_data.card import FORMAT, TABLES, dataset_card, readme
from backend.teaching_data.records import (
    DATASET_VERSION,
    AnsweredQuery,
    DatasetInfo,
    Episode,
    EpisodeInfo,
    EpisodeSource,
    TeachingData,
)

CARD_NAME = "dataset.json"
_STEPS_PER_WRITE = 4096
"""Steps buffered before a row group is written: memory stays bounded however long the run."""

EPISODE_SCHEMA = pa.schema(
    [
        ("episode_index", pa.int64()),
        ("source", pa.string()),
        ("source_id", pa.int64()),
        ("task", pa.string()),
        ("seed", pa.int64()),
        ("context", pa.list_(pa.float64())),
        ("length", pa.int64()),
        ("success", pa.bool_()),
        ("true_return", pa.float64()),
        ("teacher", pa.string()),
        ("env_steps", pa.int64()),
        ("used", pa.bool_()),
        ("final_qpos", pa.list_(pa.float64())),
        ("final_qvel", pa.list_(pa.float64())),
    ]
)

QUERY_SCHEMA = pa.schema(
    [
        ("query_id", pa.int64()),
        ("run", pa.string()),
        ("round", pa.int64()),
        ("teacher", pa.string()),
        ("created_at", pa.timestamp("us", tz="UTC")),
        ("answered_at", pa.timestamp("us", tz="UTC")),
        ("kind", pa.string()),
        ("episode_indices", pa.list_(pa.int64())),
        ("response_kind", pa.string()),
        ("response", pa.string()),
        ("response_time_ms", pa.int64()),
        ("used", pa.bool_()),
        ("oracle_response", pa.string()),
        ("gold", pa.bool_()),
    ]
)
OPTIONAL_COLUMNS = {"queries": {"gold": False}}
"""Columns later versions added, and the value they read as in an export made before them."""


def steps_schema(obs_dim: int, act_dim: int) -> pa.Schema:
    return pa.schema(
        [
            ("episode_index", pa.int64()),
            ("step", pa.int64()),
            ("observation", pa.list_(pa.float32(), obs_dim)),
            ("next_observation", pa.list_(pa.float32(), obs_dim)),
            ("action", pa.list_(pa.float32(), act_dim)),
            ("reward", pa.float64()),
            ("success", pa.bool_()),
            ("terminated", pa.bool_()),
            ("truncated", pa.bool_()),
            ("qpos", pa.list_(pa.float64())),
            ("qvel", pa.list_(pa.float64())),
        ]
    )


class DatasetError(ValueError):
    """A folder or file that is not a readable export; the message names the table or field."""


# ----- writing ----------------------------------------------------------------------------
def _fixed(arr: np.ndarray, dtype: pa.DataType) -> pa.Array:
    arr = np.ascontiguousarray(arr)
    return pa.FixedSizeListArray.from_arrays(pa.array(arr.reshape(-1), type=dtype), arr.shape[1])


def _ragged(arr: np.ndarray) -> pa.Array:
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    offsets = np.arange(0, arr.size + 1, arr.shape[1], dtype=np.int32)
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(arr.reshape(-1)))


def _step_columns(index: int, t: Trajectory) -> dict[str, pa.Array]:
    n = len(t)
    truncated = np.zeros(n, dtype=bool)
    if n and not t.terminated[-1]:
        truncated[-1] = True  # the time limit ended it
    return {
        "episode_index": pa.array(np.full(n, index, dtype=np.int64)),
        "step": pa.array(np.arange(n, dtype=np.int64)),
        "observation": _fixed(t.obs.astype(np.float32), pa.float32()),
        "next_observation": _fixed(t.next_obs.astype(np.float32), pa.float32()),
        "action": _fixed(t.actions.astype(np.float32), pa.float32()),
        "reward": pa.array(t.rewards.astype(np.float64)),
        "success": pa.array(t.successes.astype(bool)),
        "terminated": pa.array(t.terminated.astype(bool)),
        "truncated": pa.array(truncated),
        "qpos": _ragged(t.qpos[:n]),
        "qvel": _ragged(t.qvel[:n]),
    }


def _episode_row(info: EpisodeInfo, t: Trajectory, task: str) -> dict[str, Any]:
    return {
        "episode_index": info.index,
        "source": info.source.value,
        "source_id": info.source_id,
        "task": task,
        "seed": info.seed,
        "context": None if t.context is None else [float(x) for x in np.asarray(t.context).reshape(-1)],
        "length": len(t),
        "success": bool(t.success),
        "true_return": info.true_return,
        "teacher": info.teacher,
        "env_steps": info.env_steps,
        "used": info.used,
        "final_qpos": [float(x) for x in t.qpos[-1]],
        "final_qvel": [float(x) for x in t.qvel[-1]],
    }


def _query_row(q: AnsweredQuery) -> dict[str, Any]:
    return {
        "query_id": q.query_id,
        "run": q.run,
        "round": q.round,
        "teacher": q.teacher,
        "created_at": q.created_at,
        "answered_at": q.answered_at,
        "kind": q.kind.value,
        "episode_indices": list(q.episodes),
        "response_kind": RESPONSE_KIND[type(q.response)],
        "response": json.dumps(response_to_json(q.response)),
        "response_time_ms": q.response_time_ms,
        "used": q.used,
        "oracle_response": None if q.oracle is None else json.dumps(response_to_json(q.oracle)),
        "gold": q.gold,
    }


class _StepsWriter:
    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.writer = pq.ParquetWriter(path, schema, compression="zstd")
        self.schema = schema
        self.pending: list[pa.RecordBatch] = []
        self.rows = 0

    def add(self, columns: dict[str, pa.Array]) -> None:
        batch = pa.RecordBatch.from_pydict(columns, schema=self.schema)
        self.pending.append(batch)
        self.rows += batch.num_rows
        if self.rows >= _STEPS_PER_WRITE:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.writer.write_table(pa.Table.from_batches(self.pending, schema=self.schema))
        self.pending, self.rows = [], 0

    def close(self) -> None:
        self.flush()
        self.writer.close()


def write_hf(data: TeachingData, out: Path) -> dict[str, Any]:
    """Writes the export into the folder ``out`` (created; it must not hold an export already).
    Returns the card (``dataset.json``)."""
    info = data.info
    for t in TABLES:
        (out / t).mkdir(parents=True, exist_ok=True)
    episodes: list[dict[str, Any]] = []
    by_source: Counter[str] = Counter()
    steps = _StepsWriter(out / "steps" / "steps.parquet", steps_schema(info.obs_dim, info.act_dim))
    total_steps = 0
    try:
        for ep in data.episodes():
            episodes.append(_episode_row(ep.info, ep.trajectory, info.task))
            by_source[ep.info.source.value] += 1
            steps.add(_step_columns(ep.info.index, ep.trajectory))
            total_steps += len(ep.trajectory)
    finally:
        steps.close()
    pq.write_table(pa.Table.from_pylist(episodes, schema=EPISODE_SCHEMA), out / "episodes" / "episodes.parquet")
    queries = data.queries()
    pq.write_table(pa.Table.from_pylist([_query_row(q) for q in queries], schema=QUERY_SCHEMA),
                   out / "queries" / "queries.parquet")  # fmt: skip
    counts = {
        "episodes": len(episodes),
        "episodes_by_source": dict(by_source),
        "steps": total_steps,
        "queries": len(queries),
        "responses_by_kind": dict(Counter(RESPONSE_KIND[type(q.response)] for q in queries)),
    }
    card = dataset_card(info, counts)
    (out / CARD_NAME).write_text(json.dumps(card, indent=2) + "\n")
    (out / "README.md").write_text(readme(card))
    return card


# ----- reading ----------------------------------------------------------------------------
def _read_table(folder: Path, table: str, schema: pa.Schema) -> pa.Table:
    path = folder / table / f"{table}.parquet"
    if not path.is_file():
        raise DatasetError(f"{table}: missing ({table}/{table}.parquet)")
    try:
        got = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(f"{table}: not a readable parquet file ({exc})") from None
    for name, default in OPTIONAL_COLUMNS.get(table, {}).items():
        if name not in got.schema.names:
            got = got.append_column(schema.field(name), pa.array([default] * got.num_rows, schema.field(name).type))
    for fld in schema:
        if fld.name not in got.schema.names:
            raise DatasetError(f"{table}.{fld.name}: missing")
        if not got.schema.field(fld.name).type.equals(fld.type):
            raise DatasetError(f"{table}.{fld.name}: is {got.schema.field(fld.name).type}, expected {fld.type}")
    return got.select(schema.names)


def read_card(folder: Path) -> dict[str, Any]:
    """The export's ``dataset.json``, checked for this layout (cheap: no table is read)."""
    path = folder / CARD_NAME
    if not folder.is_dir():
        raise DatasetError(f"dataset: {folder} is not a folder")
    if not path.is_file():
        raise DatasetError(f"{CARD_NAME}: missing, so this is not an AILP Teach hf export")
    try:
        card = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{CARD_NAME}: not JSON ({exc})") from None
    if not isinstance(card, dict) or card.get("format") != FORMAT:
        raise DatasetError(f"{CARD_NAME}.format: must be {FORMAT!r}")
    if card.get("version") != DATASET_VERSION:
        raise DatasetError(f"{CARD_NAME}.version: {card.get('version')!r}; this version reads {DATASET_VERSION}")
    for key in ("task", "observation_space", "action_space"):
        if key not in card:
            raise DatasetError(f"{CARD_NAME}.{key}: missing")
    return card


def _floats(values: Any, what: str, dtype: type = np.float64) -> np.ndarray:
    arr: np.ndarray = np.array(values, dtype=dtype)  # a copy: arrow buffers are read-only
    if not np.isfinite(arr).all():
        raise DatasetError(f"{what}: holds a value that is not finite")
    return arr


class HfData:
    """An ``hf`` export read back whole and checked: every table, every row, every response
    against its query. Any problem raises :class:`DatasetError` before anything is returned."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.card = read_card(folder)
        obs_dim = int(self.card["observation_space"]["shape"][0])
        act_dim = int(self.card["action_space"]["shape"][0])
        eps = _read_table(folder, "episodes", EPISODE_SCHEMA).to_pylist()
        steps = _read_table(folder, "steps", steps_schema(obs_dim, act_dim))
        queries = _read_table(folder, "queries", QUERY_SCHEMA).to_pylist()
        self._rows = self._episodes(eps, steps, obs_dim, act_dim)
        self._queries = self._read_queries(queries, len(self._rows))
        info = self.card
        self._info = DatasetInfo(
            task=str(info["task"]), env_id=str(info.get("env_id", info["task"])), method=str(info.get("method", "")),
            obs_dim=obs_dim, act_dim=act_dim,
            action_low=tuple(info["action_space"].get("native_low", [-1.0] * act_dim)),
            action_high=tuple(info["action_space"].get("native_high", [1.0] * act_dim)),
            source=f"hf export {folder}", name=str(info.get("name", folder.name)), config=dict(info.get("config", {})),
            licence=str(info.get("licence", "unknown")),
        )  # fmt: skip

    def _episodes(self, eps: list[dict[str, Any]], steps: pa.Table, obs_dim: int, act_dim: int) -> list[Episode]:
        if [e["episode_index"] for e in eps] != list(range(len(eps))):
            raise DatasetError("episodes.episode_index: must be 0, 1, 2, ... in order")
        index = steps.column("episode_index").to_numpy()
        if len(index) and np.any(np.diff(index) < 0):
            raise DatasetError("steps.episode_index: steps must be in episode order")
        counts = np.bincount(index, minlength=len(eps)) if len(index) else np.zeros(len(eps), dtype=np.int64)
        if len(counts) > len(eps) or (len(index) and index.min() < 0):
            raise DatasetError("steps.episode_index: names an episode the episodes table does not hold")
        cols = {n: steps.column(n) for n in steps.schema.names}

        def matrix(name: str, width: int, dtype: type) -> np.ndarray:
            flat = cols[name].combine_chunks().flatten().to_numpy(zero_copy_only=False)
            return _floats(flat, f"steps.{name}", dtype).reshape(-1, width)

        obs, nxt, act = matrix("observation", obs_dim, np.float32), matrix("next_observation", obs_dim, np.float32), \
            matrix("action", act_dim, np.float32)  # fmt: skip
        if np.abs(act).max(initial=0.0) > 1.0 + 1e-6:
            raise DatasetError("steps.action: actions must lie in [-1, 1]")
        reward = _floats(cols["reward"].to_numpy(), "steps.reward")
        flags = {n: cols[n].to_numpy(zero_copy_only=False).astype(bool) for n in ("success", "terminated")}
        qpos, qvel = cols["qpos"].to_pylist(), cols["qvel"].to_pylist()
        step = cols["step"].to_numpy()
        out: list[Episode] = []
        start = 0
        for e in eps:
            i, n = int(e["episode_index"]), int(counts[e["episode_index"]])
            if n != e["length"] or n == 0:
                raise DatasetError(f"steps: episode {i} has {n} steps, its row says length {e['length']}")
            sl = slice(start, start + n)
            if not np.array_equal(step[sl], np.arange(n)):
                raise DatasetError(f"steps.step: episode {i}'s steps must be 0 to {n - 1} in order")
            try:
                source = EpisodeSource(e["source"])
            except ValueError:
                raise DatasetError(f"episodes.source: episode {i} has unknown source {e['source']!r}") from None
            if e["final_qpos"] is None or e["final_qvel"] is None:
                raise DatasetError(f"episodes.final_qpos: missing for episode {i}")
            try:
                qp = _floats(qpos[sl] + [e["final_qpos"]], f"steps.qpos of episode {i}")
                qv = _floats(qvel[sl] + [e["final_qvel"]], f"steps.qvel of episode {i}")
            except ValueError as exc:  # ragged rows
                raise DatasetError(f"steps.qpos: episode {i}'s states differ in size ({exc})") from None
            traj = Trajectory(
                obs=obs[sl], actions=act[sl], next_obs=nxt[sl], rewards=reward[sl], successes=flags["success"][sl],
                terminated=flags["terminated"][sl], qpos=qp, qvel=qv, task=str(e["task"]),
                context=None if e["context"] is None else _floats(e["context"], f"episodes.context of episode {i}"),
                meta={"source": source.value},
            )  # fmt: skip
            info = EpisodeInfo(index=i, source=source, source_id=int(e["source_id"]), length=n,
                               success=traj.success, true_return=e["true_return"], seed=e["seed"],
                               teacher=e["teacher"], env_steps=e["env_steps"], used=e["used"])  # fmt: skip
            out.append(Episode(info, traj))
            start += n
        return out

    def _read_queries(self, rows: list[dict[str, Any]], episodes: int) -> list[AnsweredQuery]:
        out = []
        for r in rows:
            qid = r["query_id"]
            try:
                kind = FeedbackKind(r["kind"])
            except ValueError:
                raise DatasetError(f"queries.kind: query {qid} has unknown kind {r['kind']!r}") from None
            ids = tuple(int(i) for i in (r["episode_indices"] or []))
            if len(ids) < 2 or any(not 0 <= i < episodes for i in ids) or len(set(ids)) != len(ids):
                raise DatasetError(f"queries.episode_indices: query {qid} must name 2 or more distinct episodes")
            try:
                response = response_from_json(json.loads(r["response"]))
                check_response(response, kind, len(ids))
                oracle = None if r["oracle_response"] is None else response_from_json(json.loads(r["oracle_response"]))
            except (ResponseError, ValueError, TypeError) as exc:
                raise DatasetError(f"queries.response: query {qid}: {exc}") from None
            out.append(
                AnsweredQuery(
                    query_id=int(qid),
                    run=str(r["run"]),
                    episodes=ids,
                    kind=kind,
                    response=response,
                    teacher=str(r["teacher"]),
                    round=int(r["round"]),
                    created_at=r["created_at"],
                    answered_at=r["answered_at"],
                    response_time_ms=r["response_time_ms"],
                    used=bool(r["used"]),
                    oracle=oracle,
                    gold=bool(r["gold"]),
                )
            )
        return out

    @property
    def info(self) -> DatasetInfo:
        return self._info

    def episode_infos(self) -> list[EpisodeInfo]:
        return [e.info for e in self._rows]

    def episodes(self) -> Iterator[Episode]:
        return iter(self._rows)

    def queries(self) -> list[AnsweredQuery]:
        return list(self._queries)

    def clip_of(self, index: int) -> str | None:
        return None


def read_hf(folder: Path) -> HfData:
    return HfData(folder)
