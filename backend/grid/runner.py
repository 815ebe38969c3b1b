"""``ailp grid run``: every unfinished cell of a grid as a Ray task, on a local Ray or a cluster.

Each cell runs in its own worker process (``max_calls=1``: a fresh interpreter per cell, its
memory returned when it ends) with ``--cpus-per-cell`` CPUs reserved and as many torch threads.
Cells that share a state-entropy pre-training (same task, seed and settings) wait for one Ray
task that fills that cache, instead of each computing it. Results live in the results folder,
one run folder per cell (``cell.py``); on a cluster that folder must be shared storage (NFS),
and every node must have this project installed.

Killing the driver stops its cells (Ray ends a driver's workers with it); re-running the same
command skips finished cells and resumes the others from their checkpoints.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import ray

from backend.compose import pretrain_cache_path
from backend.grid.cell import has_checkpoint, is_done, run_cell
from backend.grid.spec import Cell, GridSpec
from backend.learner.algorithms import method_info, pretrain_length
from backend.learner.config import RunConfig
from backend.learner.trainer import Progress
from backend.machine import machine_info
from backend.warm_start import warm

GRID_NAME = "grid.json"
"""The grid as last run into a results folder: what the report expects to find."""
CELLS_DIR = "cells"
SITTINGS_LOG = "sittings.jsonl"
"""One line per ``ailp grid run`` that ran cells: when, on how many CPUs, which CPU."""


def cell_dir(results: Path, cell: Cell) -> Path:
    return results / CELLS_DIR / cell.id


def cell_state(results: Path, cell: Cell, only: Collection[str] | None = None) -> str:
    """``done`` (reached its budget), ``skipped`` (unfinished, but not among the ids ``only``
    names), else ``resumes`` (from its checkpoint) or ``new``."""
    d = cell_dir(results, cell)
    if is_done(d, cell.config.steps):
        return "done"
    if only is not None and cell.id not in only:
        return "skipped"
    return "resumes" if has_checkpoint(d) else "new"


def grid_record(spec: GridSpec, source_text: str) -> dict[str, Any]:
    return {
        "name": spec.name,
        "description": spec.description,
        "reference": spec.reference,
        "figures": [{"name": f.name, "title": f.title, "variants": list(f.variants)} for f in spec.figures],
        "axes": {k: list(v) for k, v in spec.axes.items()},
        "cells": [
            {
                "id": c.id,
                "variant": c.variant,
                "task": c.config.task,
                "method": c.config.method.value,
                "seed": c.config.seed,
                "steps": c.config.steps,
                "eval_interval": c.config.eval.interval,
            }
            for c in spec.cells
        ],
        "source": source_text,
    }


@ray.remote(num_cpus=0)
class ProgressBoard:
    """Where running cells report; the driver reads it for the progress line."""

    def __init__(self) -> None:
        self.cells: dict[str, dict[str, float]] = {}

    def report(self, cell_id: str, remaining: int, rate: float) -> None:
        self.cells[cell_id] = {"remaining": remaining, "rate": rate, "at": time.time()}

    def forget(self, cell_id: str) -> None:
        self.cells.pop(cell_id, None)

    def snapshot(self) -> dict[str, dict[str, float]]:
        return dict(self.cells)


@ray.remote(max_calls=1)
def _pretrain_task(cfg: RunConfig) -> str | None:
    path = warm(cfg)
    return str(path) if path is not None else None


@ray.remote(max_calls=1)
def _cell_task(cell_id: str, variant: str, cfg: RunConfig, directory: str, board: Any, *_after: Any) -> dict[str, Any]:
    # ``_after``: the pre-training this cell loads from its cache (Ray passes its result only
    # once it is done, so the cell starts after it).
    pretrain = pretrain_length(cfg)

    def report(p: Progress) -> None:
        remaining = (cfg.steps - p.learning_steps) + max(0, pretrain - p.env_steps)
        board.report.remote(cell_id, remaining, p.steps_per_second)

    try:
        return run_cell(cell_id, variant, cfg, Path(directory), report)
    finally:
        board.forget.remote(cell_id)


@dataclass
class GridOutcome:
    done: list[str] = field(default_factory=list)
    """Cells finished in this sitting or before it."""
    failed: dict[str, str] = field(default_factory=dict)
    """Cell id -> the error that ended it."""


def _duration(seconds: float) -> str:
    m = int(seconds // 60)
    return f"{m // 60} h {m % 60:02d} min" if m >= 60 else f"{m} min" if m else f"{int(seconds)} s"


@dataclass
class _Line:
    out: TextIO
    total: int
    interval: float
    last: float = 0.0

    def show(self, done: int, failed: int, board: dict[str, dict[str, float]], queued_steps: int, queued: int) -> None:
        now = time.time()
        if now - self.last < self.interval:
            return
        self.last = now
        live = [c for c in board.values() if now - c["at"] < 120]
        rate = sum(c["rate"] for c in live)
        remaining = sum(c["remaining"] for c in live) + queued_steps
        eta = f"about {_duration(remaining / rate)} left" if rate > 0 else "time left: measuring"
        tty = getattr(self.out, "isatty", lambda: False)()
        line = (
            f"grid: {done}/{self.total} done, {len(live)} running, {queued} queued"
            + (f", {failed} failed" if failed else "")
            + f"; {rate:.0f} env steps/s; {eta}"
        )
        self.out.write(("\r" + line.ljust(100)) if tty else line + "\n")
        self.out.flush()


def run_grid(
    spec: GridSpec,
    source_text: str,
    results: Path,
    address: str | None = None,
    cpus_per_cell: int = 1,
    out: TextIO = sys.stderr,
    progress_interval: float = 30.0,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    only: Collection[str] | None = None,
) -> GridOutcome:
    """Run every cell of ``spec`` that has not reached its budget (of those whose ids are in
    ``only``, where given); returns what is done and what failed (a failed cell does not stop
    the others). ``grid.json`` describes the whole grid either way, so that the report knows
    what is missing."""
    results = results.resolve()
    results.mkdir(parents=True, exist_ok=True)
    (results / GRID_NAME).write_text(json.dumps(grid_record(spec, source_text), indent=1) + "\n")
    data_dir = results / "data"  # shared demonstrations and pre-trainings of the grid's cells

    outcome = GridOutcome()
    todo: list[tuple[Cell, RunConfig]] = []
    skipped = 0
    for cell in spec.cells:
        state = cell_state(results, cell, only)
        if state == "done":
            outcome.done.append(cell.id)
        elif state == "skipped":
            skipped += 1
        else:
            todo.append((cell, replace(cell.config, threads=cpus_per_cell, data_dir=str(data_dir))))
    line = _Line(out, len(spec.cells), progress_interval)
    left_out = f" ({skipped} unfinished left out of this sitting)" if skipped else ""
    out.write(f"grid {spec.name}: {len(spec.cells)} cells, {len(outcome.done)} done, {len(todo)} to run{left_out}\n")
    if not todo:
        return outcome

    address = address or os.environ.get("RAY_ADDRESS") or None
    if address is not None:
        ray.init(address=address, log_to_driver=False)
    elif not ray.is_initialized():
        # A small object store: cells exchange results of a few kilobytes, not tensors.
        ray.init(include_dashboard=False, log_to_driver=False, object_store_memory=200 * 2**20)
    started, t0, finished_before = datetime.now(UTC), time.perf_counter(), len(outcome.done)
    try:
        board = ProgressBoard.remote()  # type: ignore[attr-defined]
        pretrains: dict[Path, Any] = {}
        pending: dict[Any, Cell] = {}
        queued_steps = {cell.id: cfg.steps + pretrain_length(cfg) for cell, cfg in todo}
        waiting = list(todo)

        def submit(cell: Cell, cfg: RunConfig) -> None:
            deps = []
            directory = cell_dir(results, cell)
            if method_info(cfg.method).entropy_pretraining and cfg.pretrain.cache and not has_checkpoint(directory):
                key = pretrain_cache_path(cfg)
                if key not in pretrains:
                    pretrains[key] = _pretrain_task.options(num_cpus=cpus_per_cell).remote(cfg)
                deps.append(pretrains[key])
            ref = _cell_task.options(num_cpus=cpus_per_cell).remote(
                cell.id, cell.variant, cfg, str(directory), board, *deps
            )
            pending[ref] = cell

        while pending or waiting:
            # Cells start in the grid file's order: only a few more are handed to Ray than it
            # has room for, so that a cell whose pre-training is not ready does not let a later
            # one overtake it.
            slots = max(1, int(ray.cluster_resources().get("CPU", 1) // cpus_per_cell))
            while waiting and len(pending) < slots + 1:
                submit(*waiting.pop(0))
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=min(progress_interval, 5.0))
            for ref in ready:
                cell = pending.pop(ref)
                queued_steps.pop(cell.id, None)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    outcome.failed[cell.id] = str(exc).strip().splitlines()[-1][:500]
                    out.write(f"\ngrid: cell {cell.id} failed: {outcome.failed[cell.id]}\n")
                    continue
                outcome.done.append(cell.id)
                if on_result is not None:
                    on_result(result)
            snapshot = ray.get(board.snapshot.remote())
            for cid in snapshot:
                queued_steps.pop(cid, None)
            queued = sum(1 for c in pending.values() if c.id not in snapshot) + len(waiting)
            line.show(len(outcome.done), len(outcome.failed), snapshot, sum(queued_steps.values()), queued)
        out.write(f"\ngrid {spec.name}: {len(outcome.done)}/{len(spec.cells)} done, {len(outcome.failed)} failed\n")
        return outcome
    finally:
        cpus = float(ray.cluster_resources().get("CPU", 0)) if ray.is_initialized() else 0.0
        ray.shutdown()
        info = machine_info()
        sitting = {
            "started": started.isoformat(timespec="seconds"),
            "ended": datetime.now(UTC).isoformat(timespec="seconds"),
            "wall_seconds": round(time.perf_counter() - t0, 1),
            "cluster_cpus": cpus,
            "cpus_per_cell": cpus_per_cell,
            "cpu": info["cpu"],
            "cpu_flags": info["cpu_flags"],
            "finished_here": len(outcome.done) - finished_before,
            "failed_here": len(outcome.failed),
        }
        with (results / SITTINGS_LOG).open("a") as f:
            f.write(json.dumps(sitting) + "\n")
