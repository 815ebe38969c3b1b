"""Does a run started from another run's export learn faster? Button-press with the oracle, the
same settings as ``bench/teaching_data.py``'s source run, each seed twice: from scratch, and with
``--init-from`` that run's hf export (its 198 answers and its demonstration taken at step 0).

    .venv/bin/python bench/teaching_data.py                      # the source run and its export
    .venv/bin/python bench/init_from_learning.py --seeds 1 2     # two runs per seed, side by side

Runs are resumable run folders under ``--work``; re-running picks up where they stopped.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.machine import machine_info  # noqa: E402


def _cmd(args: argparse.Namespace, seed: int, out: Path, init: bool) -> list[str]:
    ailp = str(Path(sys.executable).with_name("ailp"))
    if (out / "checkpoint.pt").is_file():
        return [ailp, "train", "--resume", "--out", str(out), "--steps", str(args.steps), "--quiet"]
    cmd = [ailp, "train", "--task", "button-press", "--seed", str(seed), "--steps", str(args.steps), "--demos", "1",
           "--threads", "1", "--sac.hidden-sizes", str(args.hidden), str(args.hidden), "--prefs-per-round", "18",
           "--query-interval", str(args.steps // 10 + 1), "--eval.interval", "5000",
           "--data-dir", str(args.work / "data"), "--out", str(out), "--quiet"]  # fmt: skip
    return cmd + (["--init-from", str(args.work / "exports" / "hf")] if init else [])


def summary(run: Path) -> dict[str, Any]:
    evals = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    evals = [r for r in evals if "eval/success" in r]
    success = [r["eval/success"] for r in evals]
    first = next((r["step"] for r in evals if r["eval/success"] >= 0.9), None)
    return {"steps": [r["step"] for r in evals], "success": success, "auc": sum(success) / max(len(success), 1),
            "final": success[-1] if success else None, "first_at_0.9": first}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--work", type=Path, default=Path("runs/bench-teaching"))
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--out", default="bench/results/init_from_learning.json")
    args = p.parse_args()
    runs = {(s, init): args.work / "learning" / f"{'init' if init else 'scratch'}-s{s}" for s in args.seeds
            for init in (False, True)}  # fmt: skip
    for seed in args.seeds:  # the two runs of a seed side by side (one thread each)
        procs = [subprocess.Popen(_cmd(args, seed, runs[seed, init], init), cwd=ROOT) for init in (False, True)]
        for proc in procs:
            if proc.wait() != 0:
                raise SystemExit(f"a run failed: {proc.args}")
    named = {f"{'init' if init else 'scratch'}-s{s}": summary(path) for (s, init), path in runs.items()}
    results = {"machine": machine_info(), "settings": {k: str(v) for k, v in vars(args).items()}, "runs": named}
    for name, r in results["runs"].items():
        print(f"{name:10s} AUC {r['auc']:.2f}  final {r['final']}  first >= 0.9 at {r['first_at_0.9']}")
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
