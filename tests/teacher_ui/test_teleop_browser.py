"""Headless Chromium (Debian's) opens the teleop viewer and its screenshot shows the scene: not
blank, with the robot in view. Saved under test-output/teleop/ and copied to docs/screenshots/."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
from matplotlib import image

from teacher_ui.app import TeleopApp
from teacher_ui.session import TeleopSession
from tests.processes import free_port, wait_until
from tests.teacher_ui.driving import button_press_keys

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "test-output" / "teleop"


def test_the_viewer_shows_the_robot_and_the_task(tmp_path: Path) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    shot = OUT / "teleop-button-press.png"
    session = TeleopSession("button-press", seed=2)
    app = TeleopApp(session, None, "Practice: button-press", port=free_port()).start()
    try:
        env = {**os.environ, "TELEOP_URL": f"http://127.0.0.1:{app.port}/", "OUT_FILE": str(shot)}
        proc = subprocess.run(["node", "e2e/teleop_screenshot.mjs"], cwd=ROOT / "frontend", env=env,
                              capture_output=True, text=True, timeout=240)  # fmt: skip
    finally:
        app.stop()
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result.get("ok"), result
    assert result["external_requests"] == []  # the viewer is served whole by viser: no CDN

    pixels = image.imread(str(shot))[..., :3]  # floats in [0, 1]
    assert pixels.shape[:2] == (800, 1280)
    assert float(pixels.std()) > 0.05  # not a blank page
    # By hue, not by shade (the lighting's exposure varies from run to run): the Sawyer arm is
    # red, and a good share of the frame has its colour; the button's box is yellow-brown.
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    arm = (r - np.maximum(g, b)) > 0.15
    assert arm.mean() > 0.01, f"robot pixels: {arm.mean():.4f}"
    box = ((r - b) > 0.25) & ((g - b) > 0.15)
    assert box.mean() > 0.001, f"button box pixels: {box.mean():.4f}"
    docs = ROOT / "docs" / "screenshots"
    docs.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, docs / shot.name)


def test_a_take_by_keyboard_in_the_browser_at_960_px(tmp_path: Path) -> None:
    """A teacher at a 960 px window presses Record, then only keys: the panel sits beside the
    scene, the episode waits between key presses, and the button is pressed."""
    session = TeleopSession("button-press", seed=2)
    keys = button_press_keys(session)
    app = TeleopApp(session, None, "Practice: button-press", port=free_port()).start()
    try:
        env = {**os.environ, "TELEOP_URL": f"http://127.0.0.1:{app.port}/", "OUT_FILE": str(tmp_path / "s.png"),
               "WIDTH": "960", "CLICK": "Record", "KEYS": keys, "KEY_MS": "250", "SETTLE_MS": "1500"}  # fmt: skip
        proc = subprocess.run(["node", "e2e/teleop_screenshot.mjs"], cwd=ROOT / "frontend", env=env,
                              capture_output=True, text=True, timeout=300)  # fmt: skip
        wait_until(lambda: session.status()["holding"] or not session.running, 30, "the last move to be carried out")
        status = session.status()
    finally:
        app.stop()
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result.get("ok"), result
    assert result["layout"]["overlap_share"] == 0, result["layout"]  # the panel never covers the scene
    assert len(result["key_times"]) == len(keys) > 10
    assert status["recording"] and status["success"] and status["steps"] < status["max_steps"], status
    assert "Waiting for your next move (recording)." in result["hint"], result["hint"]
