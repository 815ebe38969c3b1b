from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select

from backend.learner.trajectory import save_trajectories
from backend.worker.db_feedback import DatabaseMetrics
from storage.db import transaction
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


def _arrays(tmp: Path) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(_npz(tmp))) as data:
        return {k: data[k] for k in data.files}


def _pack(arrays: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _with(arrays: dict[str, np.ndarray], name: str, change: Any) -> dict[str, Any]:
    out = dict(arrays)
    out[name] = change(arrays[name].copy())
    return out


def _set(index: Any, value: Any) -> Any:
    def change(a: np.ndarray) -> np.ndarray:
        a[index] = value
        return a

    return change


# (what the teacher sent, loc under body.file, words of the message)
BAD_FILES: list[tuple[str, Any, list[str], str]] = [
    ("negative lengths", lambda a: _with(a, "lengths", lambda x: np.array([42, -2])), ["lengths"], "at least one step"),
    ("NaN in obs", lambda a: _with(a, "obs", _set((3, 1), np.nan)), ["obs"], "NaN or infinite"),
    ("inf in next_obs", lambda a: _with(a, "next_obs", _set((0, 0), np.inf)), ["next_obs"], "NaN or infinite"),
    ("NaN in qpos", lambda a: _with(a, "qpos", _set((5, 0), np.nan)), ["qpos"], "NaN or infinite"),
    ("NaN in rewards", lambda a: _with(a, "rewards", _set(7, np.nan)), ["rewards"], "NaN or infinite"),
    ("obs as strings", lambda a: _with(a, "obs", lambda x: x.astype(str)), ["obs"], "must be one of bool"),
    ("obs as complex", lambda a: _with(a, "obs", lambda x: x.astype(complex)), ["obs"], "not complex128"),
    # The learner cannot convert long doubles; an upload of them used to get 201 and fail the run.
    ("obs as float128", lambda a: _with(a, "obs", lambda x: x.astype(np.longdouble)), ["obs"], "float64, not float128"),
    (
        "actions as float128",
        lambda a: _with(a, "actions", lambda x: x.astype(np.longdouble)),
        ["actions"],
        "not float128",
    ),
    # Finite in float64, but not in the float32 the networks train in (it became inf, then NaN).
    (
        "obs of 1e300",
        lambda a: _with(a, "obs", lambda x: _set((1, 0), 1e300)(x.astype(np.float64))),
        ["obs"],
        "beyond +-1e+06",
    ),
    (
        "rewards of 1e300",
        lambda a: _with(a, "rewards", lambda x: _set(4, 1e300)(x.astype(np.float64))),
        ["rewards"],
        "beyond +-1e+06",
    ),
    # A sum that wraps around in 64 bits: zero-length demonstrations, stored with 201 before.
    (
        "lengths wrapping uint64",
        lambda a: _with(a, "lengths", lambda x: np.array([2**64 - 40, 120], np.uint64)),
        ["lengths"],
        "at most",
    ),
    (
        "lengths wrapping int64",
        lambda a: _with(a, "lengths", lambda x: np.array([2**62, 2**62, 2**62, 2**62 + 80], np.int64)),
        ["lengths"],
        "at most",
    ),
    ("lengths not summing to rows", lambda a: _with(a, "lengths", lambda x: x - 1), ["obs"], "expected (78, 4)"),
    ("another task's observations", lambda a: _with(a, "obs", lambda x: np.zeros((80, 7))), ["obs"], "(80, 4)"),
    ("actions beyond 1", lambda a: _with(a, "actions", _set((2, 0), 1.5)), ["actions"], "[-1, 1]"),
    ("qpos without the extra state", lambda a: _with(a, "qpos", lambda x: x[:-2]), ["qpos"], "expected (82"),
    ("qvel of another model", lambda a: _with(a, "qvel", lambda x: np.zeros((82, 9))), ["qvel"], "expected (82, 2)"),
    ("an array missing", lambda a: {k: v for k, v in a.items() if k != "actions"}, ["actions"], "missing"),
    ("a stray array", lambda a: {**a, "evil": np.zeros(3)}, ["evil"], "not an array"),
    ("meta not JSON", lambda a: {**a, "meta": np.array("{oops")}, ["meta"], "not a JSON"),
]


def test_every_bad_file_is_refused_whole_naming_the_array(api: Any, tmp_path: Path) -> None:
    rid = api.ids["run"]
    good = _arrays(tmp_path)
    for what, make, loc, words in BAD_FILES:
        r = api.post(f"/api/runs/{rid}/demonstrations", "teacher", files={"file": ("x.npz", _pack(make(good)))})
        assert r.status_code == 422, (what, r.text)
        (err,) = r.json()["detail"]
        assert err["loc"] == ["body", "file", *loc] and words in err["msg"], (what, err)
    assert api.get(f"/api/runs/{rid}/demonstrations", "teacher").json() == []
    assert api.post(f"/api/runs/{rid}/demonstrations", "teacher",
                    files={"file": ("x.npz", _pack(good))}).status_code == 201  # fmt: skip


def test_not_an_npz_too_big_or_a_decompression_bomb(api: Any, tmp_path: Path) -> None:
    rid = api.ids["run"]

    def upload(data: bytes) -> Any:
        return api.post(f"/api/runs/{rid}/demonstrations", "teacher", files={"file": ("x.npz", data)})

    r = upload(b"not a zip file")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]
    assert "allow_pickle" not in r.text and "pickle" not in r.text
    r = upload(np.random.default_rng(0).bytes(5000))
    assert r.status_code == 422 and "pickle" not in r.text
    r = upload(b"x" * 2_000_001)
    assert r.status_code == 413 and "limit" in r.json()["detail"]
    # 0.5 MB that would decompress to 1 GiB (the limit here is the default, 64 MiB): refused
    # from the zip directory, before anything is inflated.
    bomb = _pack({"obs": np.zeros((2**27,), dtype=np.float64)})
    assert len(bomb) < 2_000_000
    r = upload(bomb)
    assert r.status_code == 422 and "more than the limit" in r.json()["detail"][0]["msg"], r.text
    r = api.post(f"/api/runs/{rid}/demonstrations", "teacher")
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]


def test_teachers_delete_only_their_own_uploads(api: Any, tmp_path: Path) -> None:
    rid = api.ids["run"]

    def upload(who: str) -> int:
        r = api.post(f"/api/runs/{rid}/demonstrations", who, files={"file": ("d.npz", _npz(tmp_path, 1))})
        assert r.status_code == 201, r.text
        return int(r.json()[0]["id"])

    def delete(demo_id: int, who: str) -> int:
        return int(api.client.delete(f"/api/demonstrations/{demo_id}", headers=api.h(who)).status_code)

    admins, teachers = upload("admin"), upload("teacher")
    assert delete(admins, "teacher") == 403 and delete(teachers, "teacher2") == 403
    assert delete(teachers, "admin") == 204 and delete(admins, "admin") == 204


def test_metrics_series_and_event_stream(api: Any) -> None:
    rid = api.ids["run"]
    sink = DatabaseMetrics(api.factory, rid)
    sink.write({"step": 0, "env_steps": 10, "eval/success": 0.1, "train/critic_loss": 2.0})
    sink.write({"step": 5, "env_steps": 15, "eval/success": 0.3})
    m = api.get(f"/api/runs/{rid}/metrics", "teacher", params={"name": ["eval/"]}).json()
    assert m["series"] == {"eval/success": [{"step": 0, "env_steps": 10, "value": 0.1},
                                            {"step": 5, "env_steps": 15, "value": 0.3}]}  # fmt: skip
    assert set(api.get(f"/api/runs/{rid}/metrics").json()["series"]) == {
        "eval/success",
        "train/critic_loss",
        "feedback/labels_given",  # the server's own: 0 labels yet
    }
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


def test_the_labels_given_series_agrees_with_the_runs_count(api: Any) -> None:
    rid = api.ids["run"]
    sink = DatabaseMetrics(api.factory, rid)
    sink.write({"step": 0, "env_steps": 100, "feedback/labels": 0})
    for label in ("left", "skip"):
        q = api.get("/api/queries/next", "teacher", params={"run_id": rid}).json()["query"]
        assert (
            api.post(f"/api/queries/{q['id']}/answer", "teacher", json={"response": f.RESPONSES[label]}).status_code
            == 200
        )
    # The learner has taken none of them yet (a worker restarted, say): its series says 0.
    sink.write({"step": 50, "env_steps": 150, "feedback/labels": 0})
    series = api.get(f"/api/runs/{rid}/metrics", params={"name": ["feedback/"]}).json()["series"]
    given = [p["value"] for p in series["feedback/labels_given"]]
    assert given[0] == 0 and given[1] == 2 and given[-1] == 2
    labels = api.get(f"/api/runs/{rid}").json()["feedback"]["labels"]
    assert given[-1] == sum(labels.values())  # what the dashboard's header shows
    assert (
        "feedback/labels_given" not in api.get(f"/api/runs/{rid}/metrics", params={"name": ["eval/"]}).json()["series"]
    )


def test_a_demonstration_a_method_would_never_read_is_refused(api: Any, tmp_path: Path) -> None:
    from storage.models import DemonstrationRecord, Run, User

    with transaction(api.factory) as s:
        from storage.models import Role

        admin = s.scalars(select(User).where(User.role == Role.ADMIN)).one()
        pebble, bc = f.run(s, admin), f.run(s, admin)
        pebble.method, bc.method = "pebble", "bc-pebble"
        ids = pebble.id, bc.id
    # PEBBLE learns from preferences alone: 409 naming it, nothing stored, no viewer, and the run says why.
    r = api.post(f"/api/runs/{ids[0]}/demonstrations", files={"file": ("d.npz", _npz(tmp_path))})
    assert r.status_code == 409 and "PEBBLE does not learn from demonstrations" in r.json()["detail"], r.text
    assert api.post(f"/api/runs/{ids[0]}/teleop").status_code == 409
    assert "PEBBLE" in api.get(f"/api/runs/{ids[0]}").json()["demonstrations_refused"]
    # BC+PEBBLE clones them before its first step: taken while no worker has started the run ...
    assert api.get(f"/api/runs/{ids[1]}").json()["demonstrations_refused"] is None
    assert api.post(f"/api/runs/{ids[1]}/demonstrations", files={"file": ("d.npz", _npz(tmp_path))}).status_code == 201
    with transaction(api.factory) as s:
        run = s.get(Run, ids[1])
        assert run is not None
        run.epoch = 1  # ... refused once one has
    r = api.post(f"/api/runs/{ids[1]}/demonstrations", files={"file": ("d.npz", _npz(tmp_path))})
    assert r.status_code == 409 and "only before its first step" in r.json()["detail"]
    # AILP reads them at every update: taken whenever the run is open.
    assert api.get(f"/api/runs/{api.ids['run']}").json()["demonstrations_refused"] is None
    with api.factory() as s:
        stored = s.scalars(select(DemonstrationRecord.run_id)).all()
    assert ids[0] not in stored and stored.count(ids[1]) == 2
