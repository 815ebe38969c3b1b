"""Real MuJoCo off-screen rendering and H.264 encoding, decoded again with ffmpeg."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sqlalchemy import select

from backend.envs import make_env
from backend.learner.rollout import rollout
from backend.render import ClipSettings, make_frame_renderer, render_clip
from backend.render.frames import state_indices
from backend.render.gl import _works, choose_gl_backend
from backend.settings import Settings
from backend.worker.rendering import ClipRenderer
from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.models import ClipStatus, QueryRecord, Role, TrajectoryRecord
from tests import factories as f


def decode(path: Path) -> tuple[np.ndarray, dict[str, Any]]:
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries",
         "stream=width,height,codec_name,pix_fmt", "-of", "json", str(path)],
        capture_output=True, check=True, text=True,
    )  # fmt: skip
    info = json.loads(probe.stdout)["streams"][0]
    raw = subprocess.run(
        ["ffmpeg", "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True, check=True,
    ).stdout  # fmt: skip
    frames = np.frombuffer(raw, dtype=np.uint8).reshape(-1, info["height"], info["width"], 3)
    return frames, info


def test_meta_world_clip_decodes_to_the_expected_frames(tmp_path: Path) -> None:
    env = make_env("button-press", 3)
    expert = env.scripted_expert()
    assert expert is not None
    traj = rollout(env, expert.act)
    env.close()
    settings = ClipSettings(width=320, height=240, stride=3, fps=25)
    with make_frame_renderer("button-press", 320, 240) as r:
        n = render_clip(r, traj, tmp_path / "a.mp4", settings)
    frames, info = decode(tmp_path / "a.mp4")
    assert n == len(state_indices(251, 3)) == 85 == len(frames)
    assert (info["codec_name"], info["pix_fmt"], info["width"], info["height"]) == ("h264", "yuv420p", 320, 240)
    mid = frames[40].astype(np.float64)
    assert mid.std() > 20  # a scene, not a blank frame
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1  # the arm moved
    # faststart: the index (moov) precedes the media data, so browsers can start at once.
    head = (tmp_path / "a.mp4").read_bytes()[:4096]
    assert head.find(b"moov") != -1 and (head.find(b"mdat") == -1 or head.find(b"moov") < head.find(b"mdat"))


def test_the_button_press_camera_frames_the_button_large_enough_to_judge() -> None:
    import mujoco

    from backend.render.frames import metaworld_camera

    env = make_env("button-press", 2)
    env.reset()
    model, data = env.unwrapped.model, env.unwrapped.data  # type: ignore[attr-defined]
    button = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "button")

    def button_pixels(camera: dict[str, Any]) -> int:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (camera["lookat"], camera["distance"],
                                                                   camera["azimuth"], camera["elevation"])  # fmt: skip
        with mujoco.Renderer(model, 240, 320) as r:
            r.enable_segmentation_rendering()
            r.update_scene(data, cam)
            seg = r.render()
        geoms = seg[..., 0][seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)]
        return int(np.isin(geoms, np.flatnonzero(model.geom_bodyid == button)).sum())

    whole_table = {"lookat": (0.0, 0.65, 0.15), "distance": 1.5, "azimuth": 135.0, "elevation": -25.0}
    before, now = button_pixels(whole_table), button_pixels(metaworld_camera("button-press"))
    env.close()
    # The red button of a 320 x 240 clip: some 15 pixels across with the whole-table camera, now
    # over twice the area.
    assert now > 2 * before > 0, (before, now)


def test_clips_follow_the_episode_layout(tmp_path: Path) -> None:
    # Two episodes of one task put the button in different places: the clip must show each
    # episode's own layout (restored from its context), not the renderer's.
    env = make_env("button-press", 0)
    a = rollout(env, lambda o: np.zeros(4))
    b = rollout(env, lambda o: np.zeros(4))
    env.close()
    assert not np.allclose(a.context, b.context)
    with make_frame_renderer("button-press", 160, 120) as r:
        fa = next(iter(r.frames(a, 300)))
        fb = next(iter(r.frames(b, 300)))
        fa2 = next(iter(r.frames(a, 300)))
    assert np.array_equal(fa, fa2)
    assert np.abs(fa.astype(int) - fb.astype(int)).mean() > 0.5


def test_an_off_screen_backend_is_available() -> None:
    assert _works("osmesa")  # the fallback
    assert choose_gl_backend("auto") in ("egl", "osmesa")


def test_renderer_marks_pairs_ready_in_priority_order(db: Any, tmp_path: Path) -> None:
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run = f.run(s, admin)
        low = f.query(s, artifacts, run, 0, priority=1)
        high = f.query(s, artifacts, run, 1, priority=5)
        for q in (low, high):
            q.ready = False
        for t in s.scalars(select(TrajectoryRecord)):
            t.clip_status = ClipStatus.PENDING
        ids = (low.id, high.id)
    settings = Settings(clip_width=64, clip_height=48)
    renderer = ClipRenderer(factory, artifacts, settings)
    try:
        assert renderer.render_one() and renderer.render_one()
        with factory() as s:
            ready = {q.id: q.ready for q in s.scalars(select(QueryRecord))}
        assert ready == {ids[0]: False, ids[1]: True}
        assert renderer.render_one() and renderer.render_one()
        assert not renderer.render_one()
    finally:
        renderer.close()
    with factory() as s:
        assert all(q.ready for q in s.scalars(select(QueryRecord)))
        for t in s.scalars(select(TrajectoryRecord)):
            frames, info = decode(artifacts.path(t.clip_path))
            assert (info["width"], info["height"]) == (64, 48)
            assert len(frames) == len(state_indices(41, settings.clip_stride))


@pytest.mark.parametrize("size", [(321, 240)])
def test_odd_sizes_are_refused(size: tuple[int, int]) -> None:
    with pytest.raises(ValueError, match="even"):
        make_frame_renderer("point-reach", *size)


def test_fast_rendering_looks_like_full_rendering() -> None:
    env = make_env("button-press", 1)
    traj = rollout(env, lambda o: np.full(4, 0.3))
    env.close()
    with make_frame_renderer("button-press", 160, 120, simplify=True) as simplified:
        a = list(simplified.frames(traj, 125))
    with make_frame_renderer("button-press", 160, 120, simplify=False) as original:
        b = list(original.frames(traj, 125))
    assert len(a) == len(b) == 3
    for x, y in zip(a, b, strict=True):
        # Simplified meshes: a pixel here and there, not a different picture.
        assert np.abs(x.astype(int) - y.astype(int)).mean() < 1.5
