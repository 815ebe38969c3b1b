"""A whole tele-operated take in headless Chromium (Debian's, WebGL in software as on a machine
without a GPU), at the viewer's default settings: a teacher presses Record, then only keys
(W/A/S/D, Q/E), planned from the layout on screen, one press every ``--key-ms``. A slow browser
is a long interval: the issue saw one mouse event every 2.6-5 s on such a machine.

For each pace (the episode waiting between moves, the default; or running on in real time) and
each interval it reports whether the button was pressed, the simulation steps used of the
episode's 250, and the take's wall time. Writes ``bench/results/teleop_take.json``.

    .venv/bin/python bench/teleop_take.py --key-ms 300 2600
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.machine import machine_info  # noqa: E402
from teacher_ui.app import TeleopApp  # noqa: E402
from teacher_ui.session import Pace, TeleopSession  # noqa: E402
from tests.processes import free_port  # noqa: E402
from tests.teacher_ui.driving import button_press_keys  # noqa: E402


def take(pace: Pace, key_ms: int, seed: int) -> dict[str, object]:
    session = TeleopSession("button-press", seed=seed)
    session.set_pace(pace)
    keys = button_press_keys(session)
    app = TeleopApp(session, None, "Practice: button-press", port=free_port()).start()
    t0 = time.monotonic()
    try:
        with tempfile.TemporaryDirectory() as d:
            env = {**os.environ, "TELEOP_URL": f"http://127.0.0.1:{app.port}/", "OUT_FILE": str(Path(d) / "s.png"),
                   "CLICK": "Record", "KEYS": keys, "KEY_MS": str(key_ms), "SETTLE_MS": "1500"}  # fmt: skip
            proc = subprocess.run(["node", "e2e/teleop_screenshot.mjs"], cwd=ROOT / "frontend", env=env,
                                  capture_output=True, text=True, timeout=1200)  # fmt: skip
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        status = session.status()
        pressed = result.get("key_times") or [0.0]
        out = {"pace": pace.value, "key_ms": key_ms, "keys": len(keys), "keys_sent": len(result.get("key_times", [])),
               "success": bool(status["success"]), "steps_used": status["steps"], "max_steps": status["max_steps"],
               "episode_ran_out": status["steps"] >= status["max_steps"],
               "keys_seconds": round(pressed[-1] - pressed[0], 1), "wall_seconds": round(time.monotonic() - t0, 1),
               "error": result.get("error")}  # fmt: skip
    finally:
        app.stop()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--key-ms", type=int, nargs="+", default=[300, 2600], help="time between key presses")
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "teleop_take.json"))
    args = p.parse_args()
    from backend.render.gl import choose_gl_backend

    os.environ.setdefault("MUJOCO_GL", choose_gl_backend("auto"))
    rows = []
    for key_ms in args.key_ms:
        for pace in (Pace.HOLD, Pace.REAL_TIME):
            rows.append(take(pace, key_ms, args.seed))
            print(json.dumps(rows[-1]), flush=True)
    summary = {"task": "button-press", "seed": args.seed, "rate_hz": 20.0, "machine": machine_info(), "takes": rows}
    Path(args.out).write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
