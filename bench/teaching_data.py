"""Export and import of a teaching dataset: a button-press run of 40k learning steps with 180
labels from the oracle, exported in every format (time and size), then read back by a new run
(``--init-from``): the import's time, and the time from its start to its first reward update.

    .venv/bin/python bench/teaching_data.py                 # trains the run once, into runs/bench-teaching
    .venv/bin/python bench/teaching_data.py --hidden 256    # the paper's networks (slower to train)

The source run's networks are small by default (``--hidden``): what is exported (episodes,
steps, labels) does not depend on them, and the run trains in minutes on two cores.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.compose import build_trainer  # noqa: E402
from backend.envs import make_env  # noqa: E402
from backend.learner.checkpoint import CHECKPOINT_NAME  # noqa: E402
from backend.learner.config import FeedbackConfig, RunConfig, SACConfig  # noqa: E402
from backend.learner.snapshots import PolicyChoice  # noqa: E402
from backend.policy_files import export_run_dir_policy  # noqa: E402
from backend.teaching_data.formats import ExportFormat, write_dataset  # noqa: E402
from backend.teaching_data.hf import read_hf  # noqa: E402
from backend.teaching_data.importing import imported_feedback  # noqa: E402
from backend.teaching_data.sources import RunFolderData  # noqa: E402
from bench.machine import machine_info  # noqa: E402


def _size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def source_config(args: argparse.Namespace, seed: int) -> RunConfig:
    rounds = args.labels // args.per_round
    return RunConfig(
        task="button-press",
        seed=seed,
        steps=args.steps,
        demos=1,
        threads=1,
        data_dir=str(args.work / "data"),
        sac=SACConfig(hidden_sizes=(args.hidden, args.hidden)),
        feedback=FeedbackConfig(prefs_per_round=args.per_round, query_interval=args.steps // rounds + 1),
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--work", type=Path, default=Path("runs/bench-teaching"))
    p.add_argument("--steps", type=int, default=40_000)
    p.add_argument("--labels", type=int, default=180)
    p.add_argument("--per-round", type=int, default=18)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--out", default="bench/results/teaching_data.json")
    args = p.parse_args()
    source = args.work / "source"
    results: dict[str, Any] = {"machine": machine_info(), "settings": {k: str(v) for k, v in vars(args).items()}}
    if not (source / CHECKPOINT_NAME).is_file():
        t0 = time.perf_counter()
        build_trainer(source_config(args, 0), source).train()
        results["source_train_seconds"] = time.perf_counter() - t0
    exports = args.work / "exports"
    shutil.rmtree(exports, ignore_errors=True)
    exports.mkdir(parents=True)
    formats: dict[str, Any] = {}
    for fmt in ExportFormat:
        out = exports / fmt.value
        t0 = time.perf_counter()
        if fmt.is_dataset:
            written = write_dataset(RunFolderData(source), fmt, out)
        else:
            written = export_run_dir_policy(source, out.with_suffix(".pt"), PolicyChoice.BEST)
            out = out.with_suffix(".pt")
        seconds = time.perf_counter() - t0
        counts = {k: v for k, v in written.items() if k in ("episodes", "steps", "queries", "frames")}
        formats[fmt.value] = {"seconds": seconds, "bytes": _size(out), **counts}
        print(f"{fmt.value:8s} {seconds:6.2f} s  {_size(out) / 1e6:7.2f} MB  {formats[fmt.value]}")
    results["exports"] = formats

    # A new run (seed 1) from the hf export: its pre-training cached first, as a warm start has it.
    cfg = replace(source_config(args, 1), init_from=str(exports / "hf"))
    build_trainer(replace(cfg, init_from=None), None).pretrain()
    t0 = time.perf_counter()
    data = read_hf(exports / "hf")
    env = make_env(cfg.task, 0)
    imp = imported_feedback(data, cfg.task, env.obs_dim, env.act_dim)
    env.close()
    results["import_seconds"] = time.perf_counter() - t0
    results["imported"] = {"answers": len(imp.answers), "trajectories": len(imp.trajectories),
                           "demonstrations": len(imp.demonstrations)}  # fmt: skip
    trainer = build_trainer(cfg, None)
    algo: Any = trainer.algo
    first: dict[str, float] = {}
    update = algo._ldre_update

    def timed() -> None:
        first.setdefault("at", time.perf_counter())
        first.setdefault("in_window", float(len(algo.rounds.prefs.window())))
        update()
        trainer.interrupt_requested = True

    algo._ldre_update = timed
    t0 = time.perf_counter()
    trainer.train()
    results["start_to_first_reward_update_seconds"] = first["at"] - t0
    results["comparisons_in_window_at_first_update"] = first["in_window"]
    print(f"import {results['import_seconds']:.2f} s of {results['imported']}; first reward update "
          f"{results['start_to_first_reward_update_seconds']:.2f} s after the start, reading "
          f"{first['in_window']:.0f} comparisons")  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
