"""How many torch threads a training worker should use: its training speed (env steps/s, SAC
updating, pre-training's state-entropy reward) with 1 and 2 threads, on an idle machine and
beside busy processes (one per core, as a grid or a test suite would be). Each condition is
measured ``--repeats`` times, interleaved, and reported as the median and the range.

    .venv/bin/python bench/worker_threads.py --seconds 40 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from fair_share import speed_beside_busy  # noqa: E402  (the same child process and measurement)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="button-press")
    p.add_argument("--seconds", type=float, default=40.0, help="training time measured per condition")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--busy", type=int, default=os.cpu_count() or 2, help="busy processes beside training")
    p.add_argument("--out", default=str(ROOT / "bench" / "results" / "worker_threads.json"))
    args = p.parse_args()
    import numpy as np

    from backend.machine import machine_info

    conditions = [(t, b) for b in (0, args.busy) for t in (1, 2)]
    runs: dict[str, list[float]] = {f"{t} thread(s), {b} busy": [] for t, b in conditions}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.repeats):
            for t, b in conditions:
                sps = speed_beside_busy(args.task, args.seconds, 0, 0.0, Path(d), threads=t, busy=b)
                runs[f"{t} thread(s), {b} busy"].append(sps)
                print(json.dumps({"threads": t, "busy": b, "steps_per_second": sps}), flush=True)
    results = [
        {
            "condition": k,
            "median_steps_per_second": round(float(np.median(v)), 2),
            "min": min(v),
            "max": max(v),
            "runs": v,
        }
        for k, v in runs.items()
    ]
    summary = {"task": args.task, "seconds": args.seconds, "repeats": args.repeats, "cpu_count": os.cpu_count(),
               "machine": machine_info(), "results": results}  # fmt: skip
    Path(args.out).write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
