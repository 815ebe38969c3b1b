"""GET /api/runs/{id}/export: the run's policy, for the admin only."""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from backend.compose import build_trainer
from backend.learner.config import to_dict
from storage.db import transaction
from tests import factories as f
from tests.conftest import tiny_config


def test_the_admin_downloads_the_policy_a_run_learned(api: Any, tmp_path: Path) -> None:
    cfg = replace(tiny_config(tmp_path), steps=200)
    with transaction(api.factory) as s:
        owner = s.get(f.User, s.get(f.Run, api.ids["run"]).owner_id)  # type: ignore[union-attr]
        run = f.Run(name="taught", task=cfg.task, method=cfg.method.value, config=to_dict(cfg), owner_id=owner.id)
        s.add(run)
        s.flush()
        rid = run.id
    r = api.get(f"/api/runs/{rid}/export", params={"format": "policy"})
    assert r.status_code == 409 and "no checkpoint yet" in r.json()["detail"]  # nothing trained yet
    trainer = build_trainer(cfg, api.artifacts.run_dir(rid))
    trainer.train()
    r = api.get(f"/api/runs/{rid}/export", params={"format": "policy"})
    assert r.status_code == 200, r.text
    assert f"run-{rid}-point-reach-latest-policy.pt" in r.headers["content-disposition"]
    policy = torch.jit.load(io.BytesIO(r.content))
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(100, trainer.env.obs_dim)), dtype=torch.float32)
    with torch.no_grad():
        ours = trainer.sac.actor.mean_action(obs)
        np.testing.assert_allclose(policy.normalized(obs).numpy(), ours.numpy(), atol=1e-6)
    assert '"env_steps": ' in policy.metadata() and f"service run {rid}" in policy.metadata()
    best = api.get(f"/api/runs/{rid}/export", params={"format": "policy", "which": "best"})
    assert best.status_code == 200, best.text
    assert "best policy" in torch.jit.load(io.BytesIO(best.content)).metadata()
    assert api.get(f"/api/runs/{rid}/export", "teacher").status_code == 403
    r = api.get(f"/api/runs/{rid}/export", params={"format": "pickle"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "format"]
    assert api.get("/api/runs/99999/export").status_code == 404


def test_the_admin_downloads_the_teaching_dataset_as_a_zip_and_a_new_run_starts_from_it(
    api: Any, tmp_path: Path
) -> None:
    import json
    import zipfile

    from storage.models import LabelRecord

    rid = api.ids["run"]
    with transaction(api.factory) as s:
        from sqlalchemy import select

        from storage.models import QueryRecord, User

        teacher = s.scalars(select(User).where(User.name == "teacher")).one()
        qs = list(s.scalars(select(QueryRecord).where(QueryRecord.run_id == rid).order_by(QueryRecord.id)))
        for q, response in zip(qs, (f.FIRST, f.SECOND, f.CANT_TELL), strict=True):
            s.add(LabelRecord(query_id=q.id, run_id=rid, user_id=teacher.id, response=response, response_version=1,
                              time_taken_ms=1200))  # fmt: skip
    assert api.get(f"/api/runs/{rid}/export", "teacher", params={"format": "hf"}).status_code == 403
    r = api.get(f"/api/runs/{rid}/export", params={"format": "hf"})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/zip" and f"run-{rid}-point-reach-hf.zip" in r.headers[
        "content-disposition"]  # fmt: skip
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        names = set(z.namelist())
        prefix = f"run-{rid}-point-reach-hf"
        assert {f"{prefix}/dataset.json", f"{prefix}/README.md", f"{prefix}/steps/steps.parquet"} <= names
        z.extractall(tmp_path / "zip")
    from backend.learner.feedback import response_from_json
    from backend.teaching_data.hf import read_hf

    data = read_hf(tmp_path / "zip" / prefix)
    got = data.queries()
    assert [q.response for q in got] == [response_from_json(x) for x in (f.FIRST, f.SECOND, f.CANT_TELL)]
    assert {q.teacher for q in got} == {got[0].teacher} and got[0].teacher.startswith("teacher-")
    assert "teacher" not in got[0].teacher.removeprefix("teacher-") and got[0].response_time_ms == 1200
    assert json.loads((tmp_path / "zip" / prefix / "dataset.json").read_text())["counts"]["queries"] == 3
    assert api.get("/api/runs/99999/export", params={"format": "hf"}).status_code == 404
    for fmt, inner in (("minari", "ailp-teach/point-reach/r-v0/data/main_data.hdf5"), ("lerobot", "meta/info.json")):
        r = api.get(f"/api/runs/{rid}/export", params={"format": fmt})
        assert r.status_code == 200, r.text
        with zipfile.ZipFile(io.BytesIO(r.content)) as z:
            assert f"run-{rid}-point-reach-{fmt}/{inner}" in z.namelist(), z.namelist()
    # A new run of the same task starts from it; another task, or no such run, is refused by name.
    created = api.post("/api/runs", json={"task": "point-reach", "method": "ailp", "demos": 0, "init_from": rid})
    assert created.status_code == 201, created.text
    assert created.json()["config"]["init_from"] == f"run:{rid}"
    for body, code, says in (
        ({"task": "point-reach", "init_from": 99999}, 404, "init_from: run 99999 does not exist"),
        ({"task": "door-close", "init_from": rid}, 409, f"init_from: run {rid} teaches point-reach"),
    ):
        r = api.post("/api/runs", json={"method": "ailp", "demos": 0, **body})
        assert r.status_code == code and says in r.json()["detail"], r.text


def _rss_kb(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(field)


def test_a_long_run_streams_out_in_bounded_memory(api: Any, tmp_path: Path) -> None:
    """10,000 steps and more, 200 labels: the export holds one episode and one row group of steps
    at a time and sends the zip in pieces, so its peak memory is far below the run's arrays."""
    import gc

    from backend.learner.trajectory import load_trajectories
    from storage.models import LabelRecord, Role

    with transaction(api.factory) as s:
        owner = s.get(f.User, s.get(f.Run, api.ids["run"]).owner_id)  # type: ignore[union-attr]
        assert owner is not None
        run = f.run(s, owner)
        run.config = to_dict(replace(tiny_config(tmp_path), demos=0))
        teacher, _ = f.user(s, Role.TEACHER, "long")
        for i in range(200):
            q = f.query(s, api.artifacts, run, 1000 + i)
            s.add(LabelRecord(query_id=q.id, run_id=run.id, user_id=teacher.id, response=f.FIRST, response_version=1))
        rid = run.id
    arrays = sum(
        sum(a.nbytes for t in load_trajectories(p)[0] for a in (t.obs, t.actions, t.next_obs, t.qpos, t.qvel))
        for p in (api.artifacts.run_dir(rid) / "trajectories").glob("*.npz")
    )

    def export() -> int:
        sent = 0
        with api.client.stream("GET", f"/api/runs/{rid}/export", params={"format": "hf"},
                               headers=api.h("admin")) as r:  # fmt: skip
            assert r.status_code == 200
            for chunk in r.iter_bytes():
                sent += len(chunk)
        return sent

    export()  # the first export imports pyarrow's writers; the second is measured
    gc.collect()
    Path("/proc/self/clear_refs").write_text("5")  # resets the peak (VmHWM) to the current RSS
    before = _rss_kb("VmRSS")
    sent = export()
    growth = (_rss_kb("VmHWM") - before) * 1024
    print(f"hf export of 400 episodes (16,000 steps), 200 labels: {sent / 1e6:.1f} MB sent, "
          f"peak memory growth {growth / 1e6:.1f} MB; the run's arrays hold {arrays / 1e6:.1f} MB")  # fmt: skip
    assert sent > 100_000
    assert growth < 32 * 2**20


def test_the_best_evaluations_clip_is_served_beside_the_latest(api: Any, point_clip: Path) -> None:
    from storage.models import MetricRecord, TrajectoryKind

    rid = api.ids["run"]
    assert api.get(f"/api/runs/{rid}/evaluation-clip", "teacher", params={"which": "best"}).json() is None
    with transaction(api.factory) as s:
        run = s.get(f.Run, rid)
        assert run is not None
        ids = {}
        for env_steps, best in ((1000, 1.0), (2000, 0.0)):
            rec = f.trajectory(s, api.artifacts, run, env_steps, clip=point_clip)
            rec.kind, rec.env_steps = TrajectoryKind.EVALUATION, env_steps
            s.add(MetricRecord(run_id=rid, name="eval/new_best", env_steps=env_steps, step=env_steps, value=best))
            s.flush()
            ids[env_steps] = rec.id
    latest = api.get(f"/api/runs/{rid}/evaluation-clip", "teacher").json()
    best = api.get(f"/api/runs/{rid}/evaluation-clip", "teacher", params={"which": "best"}).json()
    assert latest["trajectory_id"] == ids[2000] and latest["env_steps"] == 2000
    assert best["trajectory_id"] == ids[1000] and best["env_steps"] == 1000
    assert api.client.get(best["url"]).status_code == 200


def test_an_uploaded_export_is_checked_whole_and_a_new_run_starts_from_it(api: Any, tmp_path: Path) -> None:
    import zipfile

    from backend.teaching_data.formats import ExportFormat, write_dataset
    from backend.teaching_data.sources import RunFolderData

    cfg = replace(tiny_config(tmp_path), steps=200)
    build_trainer(cfg, tmp_path / "run").train()
    write_dataset(RunFolderData(tmp_path / "run"), ExportFormat.HF, tmp_path / "hf")

    def zipped(folder: Path, name: str, skip: str = "", corrupt: str = "") -> bytes:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as z:
            for p in sorted(folder.rglob("*")):
                rel = p.relative_to(folder).as_posix()
                if p.is_file() and rel != skip:
                    z.writestr(f"{name}/{rel}", b"PAR1 broken" if rel == corrupt else p.read_bytes())
        return buf.getvalue()

    datasets_dir = api.artifacts.datasets_dir()
    for bad, says in (
        (b"not a zip", "not a readable zip"),
        (zipped(tmp_path / "hf", "x", skip="dataset.json"), "not an hf export"),
        (zipped(tmp_path / "hf", "x", corrupt="steps/steps.parquet"), "steps: not a readable parquet file"),
    ):
        r = api.post("/api/datasets", files={"file": ("d.zip", bad, "application/zip")})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"], r.text
        assert says in r.json()["detail"][0]["msg"]
        assert not datasets_dir.exists() or not any(datasets_dir.iterdir())  # nothing half-imported
    good = zipped(tmp_path / "hf", "taught")
    assert api.post("/api/datasets", "teacher", files={"file": ("d.zip", good)}).status_code == 403
    r = api.post("/api/datasets", files={"file": ("d.zip", good, "application/zip")})
    assert r.status_code == 201, r.text
    dataset = r.json()
    assert dataset["task"] == "point-reach" and dataset["counts"]["queries"] > 0
    created = api.post(
        "/api/runs", json={"task": "point-reach", "demos": 0, "init_from_dataset": dataset["dataset_id"]}
    )
    assert created.status_code == 201, created.text
    assert created.json()["config"]["init_from"] == f"dataset:{dataset['dataset_id']}"
    for body, code, says in (
        ({"task": "door-close", "init_from_dataset": dataset["dataset_id"]}, 409, "teaches point-reach"),
        ({"task": "point-reach", "init_from_dataset": "0" * 16}, 404, "init_from_dataset: 0000000000000000 does"),
    ):
        r = api.post("/api/runs", json={"demos": 0, **body})
        assert r.status_code == code and says in r.json()["detail"], r.text
    r = api.post("/api/runs", json={"task": "point-reach", "init_from_dataset": dataset["dataset_id"], "init_from": 1})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "init_from_dataset"], r.text
    assert "not both" in r.json()["detail"][0]["msg"]
