"""A grid's results as the report reads them: which cells are done, partial or missing, and the
scores of the done ones per variant, task and evaluation point."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from enum import StrEnum
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from backend.grid import stability
from backend.grid.cell import SITTINGS_NAME, read_result
from backend.grid.runner import CELLS_DIR, GRID_NAME

METRICS = ("success", "normalized_return")
METRIC_LABELS = {"success": "success rate", "normalized_return": "normalised return"}


class Summary(StrEnum):
    """What one cell's curve is reduced to, for the tables and the probability of improvement."""

    AREA = "area"
    """The mean over every evaluation of the budget, learning step 0 included (the headline:
    evaluations swing by 0.5 and more between neighbours, so one point is mostly noise)."""
    FINAL = "final"
    """The evaluation at the end of the budget."""


SUMMARY_LABELS = {Summary.AREA: "area under the curve", Summary.FINAL: "final"}


@dataclass(frozen=True)
class CellState:
    id: str
    variant: str
    task: str
    seed: int
    steps: int
    """The cell's budget in this grid."""
    eval_interval: int
    result: dict[str, Any] | None
    """Its result when it reached the budget."""
    reached: int
    """Environment steps its last checkpoint holds (0: never started)."""

    @property
    def done(self) -> bool:
        return self.result is not None

    def points(self, metric: str) -> dict[int, float]:
        """Evaluation index (step / interval, rounded: evaluations fall on episode ends) ->
        value, up to the budget; empty where the task has no such metric."""
        if self.result is None:
            return {}
        last = self.steps // self.eval_interval
        out: dict[int, float] = {}
        for p in self.result["curve"]:
            k = round(p["step"] / self.eval_interval)
            if k <= last and p.get(metric) is not None:
                out[k] = float(p[metric])
        return out

    @property
    def last(self) -> int:
        """The evaluation index of the budget's end."""
        return self.steps // self.eval_interval

    def final(self, metric: str) -> float | None:
        return self.points(metric).get(self.last)

    def summary(self, metric: str, how: Summary) -> float | None:
        if how is Summary.FINAL:
            return self.final(metric)
        return stability.area(self.points(metric), self.last)


@dataclass
class GridData:
    record: dict[str, Any]
    cells: list[CellState]
    tasks: list[str] = field(default_factory=list)
    variants: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return str(self.record["name"])

    def of(self, variant: str, task: str) -> list[CellState]:
        return [c for c in self.cells if c.variant == variant and c.task == task and c.done]

    def eval_episodes(self) -> str:
        """The evaluation rollouts per point of the done cells (one number, or the ones used)."""
        n = sorted({int(c.result["config"]["eval"]["episodes"]) for c in self.cells if c.result is not None})
        return " or ".join(map(str, n)) or "?"

    def budget(self, task: str) -> int:
        return next(c.steps for c in self.cells if c.task == task)

    def interval(self, task: str) -> int:
        return next(c.eval_interval for c in self.cells if c.task == task)

    def same_budgets(self) -> bool:
        return len({(self.budget(t), self.interval(t)) for t in self.tasks}) == 1

    def axis(self) -> list[tuple[float, dict[str, int]]]:
        """The aggregate curves' points: x (learning steps, or the fraction of each task's budget
        when budgets differ) and, per task, the evaluation index there. Only points that every
        task evaluates are kept."""
        if self.same_budgets():
            t0 = self.tasks[0]
            n, iv = self.budget(t0) // self.interval(t0), self.interval(t0)
            return [(float(k * iv), dict.fromkeys(self.tasks, k)) for k in range(n + 1)]
        per_task = {t: self.budget(t) // self.interval(t) for t in self.tasks}
        common = set.intersection(*({Fraction(k, n) for k in range(n + 1)} for n in per_task.values()))
        return [(float(f), {t: int(f * n) for t, n in per_task.items()}) for f in sorted(common)]

    def scores_at(self, variant: str, metric: str, index: dict[str, int]) -> list[np.ndarray]:
        """Per task (that has any), the scores of the variant's done cells at that point."""
        out = []
        for t in self.tasks:
            vals = [c.points(metric).get(index[t]) for c in self.of(variant, t)]
            vals = [v for v in vals if v is not None]
            if vals:
                out.append(np.array(vals))
        return out

    def summaries(
        self, variant: str, metric: str, how: Summary = Summary.FINAL, tasks: list[str] | None = None
    ) -> list[np.ndarray]:
        """Per task (of ``tasks``, default all) that has any, the variant's done cells reduced by ``how``."""
        out = []
        for t in tasks or self.tasks:
            vals = [c.summary(metric, how) for c in self.of(variant, t)]
            vals = [v for v in vals if v is not None]
            if vals:
                out.append(np.array(vals))
        return out

    def tasks_with(self, variant: str, metric: str) -> list[str]:
        return [t for t in self.tasks if any(c.final(metric) is not None for c in self.of(variant, t))]


def _reached(cell_dir: Path) -> int:
    try:
        sittings = json.loads((cell_dir / SITTINGS_NAME).read_text())
        return max(int(s["to_env_steps"]) for s in sittings)
    except (OSError, ValueError, KeyError):
        return 0


def load_grid_results(results: Path) -> GridData:
    record = json.loads((results / GRID_NAME).read_text())
    cells = []
    for c in record["cells"]:
        d = results / CELLS_DIR / c["id"]
        result = read_result(d)
        if result is not None and int(result["steps"]) < int(c["steps"]):
            result = None  # a budget raised since: not done at this one
        cells.append(
            CellState(
                id=c["id"],
                variant=c["variant"],
                task=c["task"],
                seed=int(c["seed"]),
                steps=int(c["steps"]),
                eval_interval=int(c["eval_interval"]),
                result=result,
                reached=_reached(d),
            )
        )
    return GridData(
        record=record,
        cells=cells,
        tasks=list(dict.fromkeys(c.task for c in cells)),
        variants=list(dict.fromkeys(c.variant for c in cells)),
    )
