"""A short point-reach run with the oracle, exported in each dataset format and read back, and a
new run started from its hf export."""

from __future__ import annotations

import json
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from backend.compose import build_trainer, check_init_from
from backend.learner.checkpoint import load_checkpoint
from backend.learner.config import ConfigError
from backend.learner.feedback import response_from_json
from backend.learner.imported import IMPORTED
from backend.teaching_data.formats import ExportFormat, write_dataset
from backend.teaching_data.hf import DatasetError, read_hf
from backend.teaching_data.lerobot import DEFAULT_COLUMNS
from backend.teaching_data.sources import RunFolderData
from tests.conftest import tiny_config


@pytest.fixture(scope="module")
def taught(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("taught")
    cfg = tiny_config(tmp)
    build_trainer(cfg, tmp / "run").train()
    return tmp / "run"


@pytest.fixture(scope="module")
def hf_export(taught: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("hf") / "export"
    write_dataset(RunFolderData(taught), ExportFormat.HF, out)
    return out


def test_the_hf_export_reads_back_the_same_episodes_steps_and_responses(taught: Path, hf_export: Path) -> None:
    import datasets

    state = load_checkpoint(taught)["trainer"]
    store, demos = state["store"]["trajectories"], state["demos"]["trajectories"]
    answers = state["prefs"]["answers"]
    assert answers, "the tiny run asked and was answered"
    steps = datasets.load_dataset("parquet", data_dir=str(hf_export / "steps"))["train"]
    assert len(steps) == sum(len(t) for t in store) + sum(len(t) for t in demos)
    queries = datasets.load_dataset(str(hf_export), "queries")["train"]
    assert [json.loads(r) for r in queries["response"]] == [a[2] for a in answers]
    assert [list(ids) for ids in queries["episode_indices"]] == [list(a[1]) for a in answers]
    # The oracle's answer is beside the teacher's; this teacher was the oracle.
    assert queries["oracle_response"] == queries["response"]
    episodes = datasets.load_dataset(str(hf_export), "episodes")["train"]
    assert episodes["source"] == ["learner"] * len(store) + ["scripted-expert"] * len(demos)
    back = read_hf(hf_export)
    for ep, orig in zip(back.episodes(), [*store, *demos], strict=True):
        t = ep.trajectory
        for name in ("obs", "actions", "next_obs", "rewards", "successes", "terminated", "qpos", "qvel"):
            np.testing.assert_array_equal(getattr(t, name), getattr(orig, name), err_msg=name)
        np.testing.assert_array_equal(t.context, orig.context)
        assert t.obs.dtype == orig.obs.dtype and t.qpos.dtype == orig.qpos.dtype
    assert [response_from_json(a[2]) for a in answers] == [q.response for q in back.queries()]
    card = (hf_export / "README.md").read_text()
    assert card.startswith("---\nlicense: unknown") and "config_name: queries" in card and "point-reach" in card


def test_the_minari_export_loads_with_minari(taught: Path, tmp_path: Path) -> None:
    import minari

    written = write_dataset(RunFolderData(taught), ExportFormat.MINARI, tmp_path / "minari")
    state = load_checkpoint(taught)["trainer"]
    trajs = [*state["store"]["trajectories"], *state["demos"]["trajectories"]]
    os.environ["MINARI_DATASETS_PATH"] = str(tmp_path / "minari")
    try:
        ds = minari.load_dataset(written["dataset_id"])
        assert ds.total_episodes == len(trajs) and ds.total_steps == sum(len(t) for t in trajs)
        assert ds.storage.metadata["ailp_task"] == "point-reach" and ds.storage.metadata["metaworld_version"]
        for ep, t in zip(ds.iterate_episodes(), trajs, strict=True):
            np.testing.assert_array_equal(ep.observations[:-1], t.obs)
            np.testing.assert_array_equal(ep.observations[-1], t.next_obs[-1])
            np.testing.assert_array_equal(ep.actions, t.actions)
            np.testing.assert_array_equal(ep.rewards, t.rewards)
            np.testing.assert_array_equal(ep.infos["qpos"], t.qpos)
    finally:
        del os.environ["MINARI_DATASETS_PATH"]
    queries = pq.read_table(tmp_path / "minari" / written["dataset_id"] / "queries.parquet")
    assert queries.num_rows == len(state["prefs"]["answers"])


def test_the_lerobot_export_has_the_v3_layout_and_fields(taught: Path, tmp_path: Path) -> None:
    import pandas as pd

    out = tmp_path / "lerobot"
    write_dataset(RunFolderData(taught), ExportFormat.LEROBOT, out)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    for key in ("total_episodes", "total_frames", "total_tasks", "chunks_size", "fps", "splits", "data_path",
                "features"):  # fmt: skip
        assert key in info, key
    data = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0))
    wanted = {"observation.state", "action", "next.reward", "next.done", *DEFAULT_COLUMNS}
    assert set(data.schema.names) == wanted == set(info["features"])
    assert data.num_rows == info["total_frames"] and data.column("index").to_pylist() == list(range(data.num_rows))
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert len(eps) == info["total_episodes"] and eps[-1]["dataset_to_index"] == info["total_frames"]
    assert {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
            "dataset_to_index"} <= set(eps[0])  # fmt: skip
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")
    assert list(tasks.index) == ["point-reach"] and tasks.loc["point-reach", "task_index"] == 0
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert len(stats["observation.state"]["mean"]) == 4 and stats["action"]["count"] == [info["total_frames"]]


def test_a_run_started_from_an_export_holds_its_labels_and_demonstrations_at_step_0(
    hf_export: Path, tmp_path: Path
) -> None:
    exported = read_hf(hf_export)
    n_answers = len(exported.queries())
    n_demos = sum(e.info.source.is_demonstration for e in exported.episodes())
    cfg = replace(tiny_config(tmp_path), seed=1, steps=1, init_from=str(hf_export))
    check_init_from(cfg.init_from, cfg.task)
    trainer = build_trainer(cfg, tmp_path / "new")
    trainer.train()
    records = [json.loads(line) for line in (tmp_path / "new" / "metrics.jsonl").read_text().splitlines()]
    first = records[0]
    assert first["phase"] == "imported" and first["env_steps"] == 0
    assert first["feedback/imported_answers"] == n_answers and first["feedback/imported_demonstrations"] == n_demos
    rounds = trainer.algo.rounds  # type: ignore[attr-defined]
    assert len(rounds.prefs.answers) >= n_answers
    imported = [i for i, t in enumerate(trainer.store.trajectories) if IMPORTED in t.meta]
    assert imported and not set(imported) & set(trainer.store.recent_ids(10_000))  # never asked about again
    assert len(trainer.demos) == cfg.demos + n_demos
    # The shared pre-training cache holds none of them: other runs of this seed start clean.
    import torch

    from backend.compose import pretrain_cache_path

    cached = torch.load(pretrain_cache_path(cfg), weights_only=False)
    assert not any(IMPORTED in t.meta for t in cached["store"]["trajectories"])


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_a_bad_dataset_is_refused_naming_the_problem(hf_export: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=re.escape("init-from: dataset.json: missing")):
        check_init_from(str(tmp_path), "point-reach")
    with pytest.raises(ConfigError, match="teaches point-reach, this run's task is button-press"):
        check_init_from(str(hf_export), "button-press")
    corrupt = _copy(hf_export, tmp_path / "corrupt")
    (corrupt / "steps" / "steps.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(DatasetError, match=re.escape("steps: not a readable parquet file")):
        read_hf(corrupt)
    bad = _copy(hf_export, tmp_path / "bad-response")
    table = pq.read_table(bad / "queries" / "queries.parquet")
    col = table.schema.get_field_index("response")
    table = table.set_column(col, "response", pa.array(['{"kind": "ranking", "order": [[0]]}'] * table.num_rows))
    pq.write_table(table, bad / "queries" / "queries.parquet")
    with pytest.raises(DatasetError, match=re.escape("queries.response: query 0: kind: this query asks for a pref")):
        read_hf(bad)
    missing = _copy(hf_export, tmp_path / "missing-episode")
    eps = pq.read_table(missing / "episodes" / "episodes.parquet")
    pq.write_table(eps.slice(0, eps.num_rows - 1), missing / "episodes" / "episodes.parquet")
    with pytest.raises(DatasetError, match=re.escape("steps.episode_index")):
        read_hf(missing)
    # A run told to start from a corrupt export never starts: nothing of it is taken.
    cfg = replace(tiny_config(tmp_path), steps=1, init_from=str(corrupt))
    trainer = build_trainer(cfg, tmp_path / "never")
    with pytest.raises(ConfigError, match=re.escape("init-from: steps: not a readable parquet file")):
        trainer.train()
    assert trainer.env_steps == 0 and not trainer.store.trajectories and not trainer.imported


def test_the_lerobot_export_renders_a_frame_per_step_when_asked(taught: Path, tmp_path: Path) -> None:
    import subprocess

    out = tmp_path / "lerobot"
    written = write_dataset(RunFolderData(taught), ExportFormat.LEROBOT, out, videos=True)
    info = json.loads((out / "meta" / "info.json").read_text())
    feature = info["features"]["observation.images.main"]
    assert feature["dtype"] == "video" and feature["shape"] == [240, 320, 3] and info["video_path"]
    video = out / info["video_path"].format(video_key="observation.images.main", chunk_index=0, file_index=0)
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                            "stream=nb_read_frames,codec_name,width", "-of", "json", str(video)],
                           capture_output=True, text=True, check=True)  # fmt: skip
    stream = json.loads(probe.stdout)["streams"][0]
    assert int(stream["nb_read_frames"]) == info["total_frames"] == written["videos"]
    assert stream["codec_name"] == "h264" and stream["width"] == 320
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    key = "videos/observation.images.main"
    for ep in eps:  # each episode's frames follow the last one's, one per step
        assert ep[f"{key}/from_timestamp"] * info["fps"] == pytest.approx(ep["dataset_from_index"])
        assert ep[f"{key}/to_timestamp"] * info["fps"] == pytest.approx(ep["dataset_to_index"])


def test_gold_answers_are_marked_and_a_new_run_does_not_train_on_them(hf_export: Path, tmp_path: Path) -> None:
    """The queries table says which answers were to gold queries; importing skips those, and an
    export written before the column existed reads as having none."""
    from backend.teaching_data.importing import imported_feedback

    marked = _copy(hf_export, tmp_path / "gold")
    table = pq.read_table(marked / "queries" / "queries.parquet")
    gold = [i % 2 == 0 for i in range(table.num_rows)]
    table = table.set_column(table.schema.get_field_index("gold"), "gold", pa.array(gold))
    pq.write_table(table, marked / "queries" / "queries.parquet")
    back = read_hf(marked)
    assert [q.gold for q in back.queries()] == gold
    imported = imported_feedback(back, "point-reach", back.info.obs_dim, back.info.act_dim)
    assert len(imported.answers) == table.num_rows - sum(gold)

    old = _copy(hf_export, tmp_path / "before-gold")
    table = pq.read_table(old / "queries" / "queries.parquet")
    pq.write_table(table.drop_columns(["gold"]), old / "queries" / "queries.parquet")
    assert not any(q.gold for q in read_hf(old).queries()) and len(read_hf(old).queries()) == table.num_rows
