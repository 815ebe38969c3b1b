"""What the upload check accepts, the learner can use: a file drawn within the documented format
(any dtype, any values, any episode lengths) is either refused naming an array, or added to a
run's demonstrations and trained on without failing it."""

from __future__ import annotations

import io
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from backend.compose import build_trainer
from backend.learner.trajectory_check import TrajectoryFileError, check_file, shape_of_task
from tests.conftest import tiny_config

SHAPE = shape_of_task("point-reach")
DTYPES = ["bool", "int8", "int64", "uint64", "float16", "float32", "float64", "longdouble", "complex128"]


ARRAYS = ("obs", "next_obs", "actions", "rewards", "qpos", "qvel")


@st.composite
def _files(draw: st.DrawFn) -> dict[str, np.ndarray]:
    """A valid file with up to three things changed: an array's dtype, one of its values (huge,
    tiny, NaN, infinite), or the lengths' dtype and a sum that wraps around in 64 bits."""
    lengths = draw(st.lists(st.integers(1, 5), min_size=1, max_size=3))
    total, n = sum(lengths), len(lengths)
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    out: dict[str, np.ndarray] = {
        "lengths": np.array(lengths, dtype=np.int64),
        "obs": rng.normal(size=(total, SHAPE.obs_dim)).astype(np.float32),
        "next_obs": rng.normal(size=(total, SHAPE.obs_dim)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (total, SHAPE.act_dim)).astype(np.float32),
        "rewards": rng.normal(size=total),
        "successes": np.zeros(total, bool),
        "terminated": np.zeros(total, bool),
        "qpos": rng.normal(size=(total + n, SHAPE.nq)),
        "qvel": rng.normal(size=(total + n, SHAPE.nv)),
    }
    for change in draw(st.lists(st.sampled_from(["dtype", "value", "lengths"]), max_size=3)):
        name = draw(st.sampled_from(ARRAYS))
        if change == "dtype":
            out[name] = out[name].astype(np.dtype(draw(st.sampled_from(DTYPES))))
        elif change == "value":
            a = out[name].astype(np.float64)
            value = draw(st.sampled_from([1e300, -1e300, 3e38, 1e20, 1e7, 5e5, 1e-300, np.nan, np.inf]))
            a.flat[draw(st.integers(0, a.size - 1))] = value
            out[name] = a
        else:
            kind = draw(st.sampled_from(["uint64-wrap", "int32", "uint8"]))
            if kind == "uint64-wrap":  # sums to the rows in 64 bits, and is no episode at all
                out["lengths"] = np.array([2**64 - 40, total + 40], dtype=np.uint64)
            else:
                out["lengths"] = out["lengths"].astype(kind)
    return out


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(arrays=_files())
def test_an_upload_is_refused_or_trained_on(arrays: dict[str, np.ndarray], tmp_path_factory: object) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    tmp = Path(str(tmp_path_factory.mktemp("upload")))  # type: ignore[attr-defined]
    path = tmp / "demo.npz"
    path.write_bytes(buf.getvalue())
    assert zipfile.is_zipfile(path)
    try:
        demos = check_file(path, SHAPE, 10_000_000)
    except TrajectoryFileError as exc:
        assert str(exc).split(": ")[0] in {*arrays, "file"}, exc  # names the array at fault
        return
    cfg = tiny_config(tmp, steps=30, demos=0)
    cfg = replace(cfg, pretrain=replace(cfg.pretrain, random_steps=40, entropy_steps=0, cache=False))
    trainer = build_trainer(cfg, None)
    trainer.demos.add(demos)  # as take_demonstrations adds an upload
    trainer.train()
    assert trainer.algo.ldre.updates > 0  # type: ignore[attr-defined]
    for p in trainer.sac.actor.parameters():
        assert torch.isfinite(p).all()
    assert all(np.isfinite(t.true_return) for t in trainer.store.trajectories)
