from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from backend.learner.trajectory import save_trajectories
from backend.worker.db_feedback import DatabaseMetrics
from tests import factories as f


def _npz(tmp: Path, n: int = 2) -> bytes:
    path = tmp / "demos.npz"
    save_trajectories(path, [f.point_reach_trajectory(i) for i in range(n)], {"task": "point-reach"})
    return path.read_bytes()


def test_upload_list_and_delete_demonstrations(api: Any, tmp_path: Path) -> None:
    rid = api.ids["run"]
    r = api.post(f"/api/runs/{rid}/demonstrations", "teacher", files={"file": ("mine.npz", _npz(tmp_path))})
    assert r.status_code == 201, r.text
    demos = r.json()
    assert [d["length"] for d in demos] == [40, 40] and not demos[0]["used"]
    listed = api.get(f"/api/runs/{rid}/demonstrations", "teacher").json()
    assert [d["id"] for d in listed] == [d["id"] for d in demos]
    r = api.client.delete(f"/api/demonstrations/{demos[0]['id']}", headers=api.h("teacher"))
    assert r.status_code == 204
    assert len(api.get(f"/api/runs/{rid}/demonstrations", "teacher").json()) == 1
    assert api.client.delete(f"/api/demonstrations/{demos[1]['id']}", headers=api.h("outsider")).status_code == 404


def test_bad_uploads_are_refused_whole(api: Any, tmp_path: Path) -> None:
    rid = api.ids["run"]

    def upload(data: bytes) -> Any:
        return api.post(f"/api/runs/{rid}/demonstrations", "teacher", files={"file": ("x.npz", data)})

    r = upload(b"not a zip file")
    assert r.status_code == 422 and "file" in r.json()["detail"]
    buf = io.BytesIO()
    np.savez(buf, obs=np.zeros((3, 4)))
    r = upload(buf.getvalue())
    assert r.status_code == 422 and "missing arrays" in r.json()["detail"]
    # The right format for another task: wrong observation size.
    traj = f.point_reach_trajectory(0)
    traj.obs = np.zeros((40, 7), dtype=np.float32)
    save_trajectories(tmp_path / "bad.npz", [traj], {})
    r = upload((tmp_path / "bad.npz").read_bytes())
    assert r.status_code == 422 and "obs has shape (40, 7), expected (T, 4)" in r.json()["detail"]
    r = upload(b"x" * 2_000_001)
    assert r.status_code == 413 and "limit" in r.json()["detail"]
    r = api.post(f"/api/runs/{rid}/demonstrations", "teacher")
    assert r.status_code == 422 and "file" in r.text
    assert api.get(f"/api/runs/{rid}/demonstrations", "teacher").json() == []


def test_metrics_series_and_event_stream(api: Any) -> None:
    rid = api.ids["run"]
    sink = DatabaseMetrics(api.factory, rid)
    sink.write({"step": 0, "env_steps": 10, "eval/success": 0.1, "train/critic_loss": 2.0})
    sink.write({"step": 5, "env_steps": 15, "eval/success": 0.3})
    m = api.get(f"/api/runs/{rid}/metrics", "teacher", params={"name": ["eval/"]}).json()
    assert m["series"] == {"eval/success": [{"step": 0, "env_steps": 10, "value": 0.1},
                                            {"step": 5, "env_steps": 15, "value": 0.3}]}  # fmt: skip
    assert set(api.get(f"/api/runs/{rid}/metrics").json()["series"]) == {"eval/success", "train/critic_loss"}
    with api.client.stream(
        "GET", f"/api/runs/{rid}/events", headers=api.h("teacher"), params={"after": 0, "timeout": 1.0}
    ) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        text = "".join(r.iter_text())
    events = [blk for blk in text.split("\n\n") if blk.startswith("id:")]
    kinds = [line.split(": ", 1)[1] for blk in events for line in blk.splitlines() if line.startswith("event:")]
    assert kinds.count("evaluation") == 2
    data = [json.loads(line[6:]) for blk in events for line in blk.splitlines() if line.startswith("data:")]
    assert data[-1]["eval/success"] == 0.3
