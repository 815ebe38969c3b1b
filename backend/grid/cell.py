"""One grid cell on disk: its run folder, its result file, and running it to its budget.

A cell folder is an ordinary run folder (``config.json``, ``metrics.jsonl``, ``checkpoint.pt``:
``ailp eval`` and ``ailp train --resume`` work on it) plus:

- ``result.json``: written when the cell reached its budget; its evaluation curve, the steps
  reached, and the sittings that produced them (machine, seconds, steps);
- ``sittings.json``: the same record of sittings, updated at every checkpoint, so that the time
  of an interrupted sitting is counted up to its last checkpoint (the rest is recomputed).

Nothing here imports Ray: a cell runs the same in a Ray worker, a test, or a shell.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from backend.compose import METRICS_NAME, build_trainer, resume_trainer
from backend.learner.checkpoint import CHECKPOINT_NAME
from backend.learner.config import RunConfig, to_dict
from backend.learner.metrics import read_metrics
from backend.learner.trainer import Progress, Trainer
from backend.machine import machine_info

RESULT_NAME = "result.json"
SITTINGS_NAME = "sittings.json"
LOCK_NAME = ".lock"
RESULT_VERSION = 1

CURVE_KEYS = {"success": "eval/success", "normalized_return": "eval/normalized_return", "return": "eval/return"}
"""The result's curve fields and the metric each one comes from."""

ProgressReport = Callable[[Progress], None]


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


def read_result(cell_dir: Path) -> dict[str, Any] | None:
    """The cell's result, or None when it has not reached a budget yet (or the file is not one)."""
    path = cell_dir / RESULT_NAME
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("version") == RESULT_VERSION else None


def is_done(cell_dir: Path, steps: int) -> bool:
    result = read_result(cell_dir)
    return result is not None and int(result["steps"]) >= steps


def has_checkpoint(cell_dir: Path) -> bool:
    return (cell_dir / CHECKPOINT_NAME).is_file()


def eval_curve(cell_dir: Path) -> list[dict[str, Any]]:
    """The evaluations of the cell's metrics log, one point per evaluation."""
    path = cell_dir / METRICS_NAME
    if not path.is_file():
        return []
    return [
        {"step": int(r["step"]), **{k: r.get(m) for k, m in CURVE_KEYS.items()}}
        for r in read_metrics(path)
        if "eval/success" in r
    ]


@contextmanager
def _exclusive(cell_dir: Path) -> Iterator[None]:
    """One process per cell: a second one (a re-run beside a driver that has not died yet) waits."""
    cell_dir.mkdir(parents=True, exist_ok=True)
    with (cell_dir / LOCK_NAME).open("w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


class _Sittings:
    """The sittings that produced the cell's surviving steps, saved with each checkpoint."""

    def __init__(self, cell_dir: Path, threads: int) -> None:
        self.path = cell_dir / SITTINGS_NAME
        try:
            self.done: list[dict[str, Any]] = json.loads(self.path.read_text())
        except (OSError, ValueError):
            self.done = []
        self.t0 = time.perf_counter()
        self.current: dict[str, Any] = {**machine_info(), "threads": threads, "seconds": 0.0}

    def resumed_at(self, env_steps: int) -> None:
        # Sittings recorded past the checkpoint we resume from were lost work; they end there.
        for s in self.done:
            s["to_env_steps"] = min(int(s["to_env_steps"]), env_steps)
        self.done = [s for s in self.done if s["to_env_steps"] > s["from_env_steps"]]
        self.current["from_env_steps"] = env_steps

    def checkpointed(self, trainer: Trainer) -> None:
        self.current.update(seconds=round(time.perf_counter() - self.t0, 1), to_env_steps=trainer.env_steps)
        _write_json(self.path, self.all())

    def all(self) -> list[dict[str, Any]]:
        return [*self.done, self.current] if "to_env_steps" in self.current else list(self.done)


def run_cell(
    cell_id: str,
    variant: str,
    cfg: RunConfig,
    cell_dir: Path,
    report: ProgressReport | None = None,
) -> dict[str, Any]:
    """Run the cell to ``cfg.steps`` learning steps: from its checkpoint where it has one (an
    interrupted sitting, or a finished cell whose budget was raised), from scratch otherwise.
    Returns its result (also written to ``result.json``)."""
    with _exclusive(cell_dir):
        done = read_result(cell_dir)
        if done is not None and int(done["steps"]) >= cfg.steps:
            return done
        sittings = _Sittings(cell_dir, cfg.threads)

        def on_checkpoint(trainer: Trainer, _path: Path) -> None:
            sittings.checkpointed(trainer)

        if has_checkpoint(cell_dir):
            trainer = resume_trainer(cell_dir, config=cfg, on_checkpoint=on_checkpoint)
        else:
            trainer = build_trainer(cfg, cell_dir, on_checkpoint=on_checkpoint)
            # A sitting that died before its first checkpoint left records that this start
            # recomputes: drop them, as a resume drops those after its checkpoint.
            trainer.log.truncate_after(-1)
        sittings.resumed_at(trainer.env_steps)
        try:
            trainer.train(on_progress=report)
        finally:
            trainer.close()
        result = {
            "version": RESULT_VERSION,
            "id": cell_id,
            "variant": variant,
            "task": cfg.task,
            "method": cfg.method.value,
            "seed": cfg.seed,
            "steps": trainer.learning_steps,
            "env_steps": trainer.env_steps,
            "labels": trainer.progress().labels,
            "curve": eval_curve(cell_dir),
            "sittings": sittings.all(),
            "config": to_dict(replace(cfg, steps=trainer.learning_steps)),
        }
        _write_json(cell_dir / RESULT_NAME, result)
        return result
