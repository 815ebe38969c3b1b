"""The tele-operation control loop while a learner trains on the same machine.

    python bench/teleop.py --seconds 20 --rate 20

A viewer for button-press (``teacher_ui``) runs its control loop; headless Chromium (Debian's)
is the browser and records when each websocket frame arrives; a driver moves the gizmo through
the app's own handler 30 times a second along a path in front of the robot. Beside them,
``ailp train`` trains button-press at the worker's niceness (10) with one torch thread, as a
worker would. Prints and writes to ``bench/results/teleop.json``:

- simulation steps/s (the rate the teacher set, if the loop keeps up);
- pose updates/s: batches of moved bodies the app sent, and websocket frames the browser got;
- move-to-update latency: from a gizmo move to the first frame the browser receives after it
  (the simulation reacts at its next tick, so at 20 steps/s up to 50 ms of it is that wait).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from machine import machine_info

from teacher_ui.app import TeleopApp
from teacher_ui.session import TeleopSession

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "teleop.json"


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--rate", type=float, default=20.0, help="simulation steps per second")
    p.add_argument("--no-training", action="store_true", help="without the learner beside it")
    args = p.parse_args()

    train = None
    if not args.no_training:
        cmd = [sys.executable, "-m", "backend.cli", "train", "--task", "button-press", "--steps", "1000000",
               "--threads", "1", "--quiet", "--out", str(ROOT / "runs" / "bench-teleop-train")]  # fmt: skip
        train = subprocess.Popen(["nice", "-n", "10", *cmd], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(15)  # past its start-up, into training
    session = TeleopSession("button-press", seed=0)
    session.set_rate(args.rate)
    app = TeleopApp(session, None, "bench", port=_free_port()).start()
    frames_file = ROOT / "runs" / "bench-teleop-frames.json"
    frames_file.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "TELEOP_URL": f"http://127.0.0.1:{app.port}/", "SECONDS": str(args.seconds + 8),
           "OUT_FILE": str(frames_file)}  # fmt: skip
    browser = subprocess.Popen(["node", "e2e/teleop_frames.mjs"], cwd=ROOT / "frontend", env=env,
                               stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert browser.stdout is not None
    assert browser.stdout.readline().strip() == "connected", "the browser did not open the viewer"
    time.sleep(3)  # the initial scene has arrived
    moves: list[float] = []
    start = session.target.copy()
    s0, u0 = app.stats.sim_steps, app.stats.pose_updates
    t0 = time.time()
    session.reset()
    while time.time() - t0 < args.seconds:
        k = len(moves)
        if session.steps >= session.max_steps - 5:
            session.reset()  # a new episode before this one ends: the loop never idles
        offset = np.array([0.1 * np.sin(k / 15), 0.05 * np.sin(k / 23), 0.05 * np.cos(k / 15)])
        moves.append(time.time())
        app.on_gizmo(start + offset)
        time.sleep(1 / 30)
    t1 = time.time()
    sim_steps, updates = app.stats.sim_steps - s0, app.stats.pose_updates - u0
    browser.wait(60)
    app.stop()
    if train is not None:
        train.terminate()
        train.wait(30)
    frames = [f[0] for f in json.loads(frames_file.read_text())]
    window = [f for f in frames if t0 <= f <= t1]
    arrivals = np.array(sorted(frames))
    lat = []
    for m in moves:
        i = int(np.searchsorted(arrivals, m))
        if i < len(arrivals):
            lat.append(arrivals[i] - m)
    lat_ms = np.array(lat) * 1000
    result = {
        "seconds": round(t1 - t0, 2),
        "rate_set": args.rate,
        "training_beside": not args.no_training,
        "sim_steps_per_second": round(sim_steps / (t1 - t0), 1),
        "pose_batches_sent_per_second": round(updates / (t1 - t0), 1),
        "frames_received_per_second": round(len(window) / (t1 - t0), 1),
        "move_to_update_ms": {
            "median": round(float(np.median(lat_ms)), 1),
            "p95": round(float(np.percentile(lat_ms, 95)), 1),
            "max": round(float(lat_ms.max()), 1),
            "moves": len(lat),
        },
        "machine": machine_info(),
    }
    print(json.dumps(result, indent=1))
    results = json.loads(RESULTS.read_text()) if RESULTS.is_file() else []
    results.append(result)
    RESULTS.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
