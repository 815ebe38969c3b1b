"""A grid file: the axes of a comparison, their cartesian product as cells, and the budgets.

    name = "fig2-reduced"
    description = "..."
    steps = 40000                      # learning steps of every cell (pre-training excluded)
    [steps_per_task]                   # optional: a task's own budget
    drawer-close = 10000
    [config]                           # any RunConfig fields, for every cell
    eval = { interval = 2500, episodes = 10 }
    [axes]                             # short names (alpha, demos, ...) or dotted paths
    task = ["button-press", "drawer-close"]
    method = ["ailp", "pebble"]
    demos = [0, 1]
    seed = [0, 1, 2]
    [[exclude]]                        # a cell matching every key here is left out
    method = "ailp"
    demos = 0
    [report]
    reference = "ailp"                 # the variant whose probability of improvement is shown
    [[report.figures]]
    name = "q1"
    title = "Q1: preferences only"
    variants = ["ailp demos=0", "pebble"]   # optional; all variants when absent

A setting that a cell's method does not read (the demonstrations of PEBBLE, the preference
schedule of AIRL) is reset to its default, so the product never runs one learner twice under
two names. Every cell's configuration is checked like any run's before anything starts.
"""

from __future__ import annotations

import copy
import fnmatch
import itertools
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from backend.compose import check_config
from backend.envs import validate_task
from backend.learner.algorithms import method_info
from backend.learner.config import (
    COMMON_FIELDS,
    ConfigError,
    RunConfig,
    from_dict,
    merge_config,
    short_repr,
    to_dict,
)
from backend.learner.config_schema import leaf_fields

SHORT_TO_PATH: dict[str, str] = {short: path for path, short in COMMON_FIELDS.items()}
"""An axis may be named by its short name (the CLI's ``--alpha``) or by its dotted path."""

NOT_AN_AXIS = ("steps", "data_dir", "threads", "device", "checkpoint_interval", "demo_file")
"""Budgets and the machine's settings belong to the grid's runner, not to a comparison."""

_TOP_KEYS = {"name", "description", "steps", "steps_per_task", "config", "axes", "exclude", "report"}

_DEFAULTS = to_dict(RunConfig())


def _axis_path(name: str, where: str = "axes") -> str:
    path = SHORT_TO_PATH.get(name, name)
    if path in NOT_AN_AXIS:
        raise ConfigError(f"{where}.{name}: not an axis (the budget is `steps`; the machine's settings are flags)")
    if path not in {f.path for f in leaf_fields(RunConfig)}:
        raise ConfigError(f"{where}.{name}: not a config field")
    return path


def _get(d: dict[str, Any], path: str) -> Any:
    for part in path.split("."):
        d = d[part]
    return d


def _set(d: dict[str, Any], path: str, value: Any) -> None:
    *parents, last = path.split(".")
    for p in parents:
        d = d.setdefault(p, {})
    d[last] = value


def _read(cfg: RunConfig, path: str) -> Any:
    return _get(to_dict(cfg), path)


_PREFERENCE_LOSS = ("ldre.alpha", "ldre.pref_loss", "ldre.use_log_pi", "ldre.margin")


def reads_field(cfg: RunConfig, path: str) -> bool:
    """Whether the cell's method reads the setting ``path``."""
    info = method_info(cfg.method)
    section = path.split(".")[0] if "." in path else None
    if path in ("demos", "demo_kind"):
        return info.uses_demonstrations
    if section in ("ldre", "pebble", "bc", "drex") and section not in info.sections:
        return False
    if path == "teacher" or section == "feedback" or path in _PREFERENCE_LOSS:
        return info.uses_preferences
    return True


@dataclass(frozen=True)
class Cell:
    """One learner of the grid: a task, a variant (the other axes) and a seed."""

    variant: str
    """The values of the axes other than task and seed that the method reads, e.g.
    ``ailp demos=1``: the same across tasks and seeds, so curves aggregate over them."""
    config: RunConfig
    """The whole run configuration, budget included."""

    @property
    def id(self) -> str:
        """Stable across budgets, so that a larger budget extends a finished cell."""
        return f"{self.config.task}/{self.variant.replace(' ', '_')}/seed-{self.config.seed}"


@dataclass(frozen=True)
class FigureSpec:
    name: str
    """File name of the figure (``<name>.png``)."""
    title: str
    variants: tuple[str, ...] = ()
    """The variants drawn; all of the grid's when empty."""


@dataclass(frozen=True)
class GridSpec:
    name: str
    description: str
    cells: tuple[Cell, ...]
    axes: dict[str, tuple[Any, ...]]
    """Axis path -> values, as written (for the report's labels)."""
    reference: str | None = None
    """The variant compared against every other one (probability of improvement)."""
    figures: tuple[FigureSpec, ...] = field(default_factory=tuple)

    @property
    def variants(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(c.variant for c in self.cells))

    def budget(self, task: str) -> int:
        return next(c.config.steps for c in self.cells if c.config.task == task)

    def select(self, patterns: Sequence[str]) -> tuple[Cell, ...]:
        """The cells whose id matches any of the shell-style ``patterns`` (``window-open/sac/*``):
        a sitting that runs part of the grid. A pattern that matches no cell is an error, so a
        typo does not quietly run nothing."""
        for pattern in patterns:
            if not any(fnmatch.fnmatchcase(c.id, pattern) for c in self.cells):
                raise ConfigError(
                    f"--cells: {pattern!r} matches no cell of grid {self.name} "
                    f"(cell ids look like {self.cells[0].id}; --dry-run lists them)"
                )
        return tuple(c for c in self.cells if any(fnmatch.fnmatchcase(c.id, p) for p in patterns))


def _variant(cfg: RunConfig, paths: list[str]) -> str:
    parts = [cfg.method.value]
    for p in paths:
        if p in ("task", "seed", "method") or not reads_field(cfg, p):
            continue
        v = _read(cfg, p)
        parts.append(f"{COMMON_FIELDS.get(p, p)}={v}")
    return " ".join(parts)


def _canonical(data: dict[str, Any], paths: list[str]) -> dict[str, Any]:
    """Settings the cell's method does not read, back to their defaults."""
    cfg = from_dict(RunConfig, data)
    out = copy.deepcopy(data)
    for p in paths:
        if not reads_field(cfg, p):
            # No demonstrations is what a method that reads none gets (the default is 1).
            _set(out, p, 0 if p == "demos" else copy.deepcopy(_get(_DEFAULTS, p)))
    return out


def _matches(data: dict[str, Any], rule: dict[str, Any]) -> bool:
    return all(_get(data, path) == value for path, value in rule.items())


def parse_grid(text: str, source: str = "grid") -> GridSpec:
    """A grid file's cells, every one checked; raises ConfigError naming the key."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not TOML: {exc}") from None
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"{unknown[0]}: not a grid key (known: {', '.join(sorted(_TOP_KEYS))})")
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError("name: a grid needs a name")
    steps = raw.get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ConfigError(f"steps: a positive number of learning steps per cell, got {short_repr(steps)}")
    per_task_raw = raw.get("steps_per_task", {})
    if not isinstance(per_task_raw, dict) or not all(isinstance(v, int) and v >= 1 for v in per_task_raw.values()):
        raise ConfigError("steps_per_task: a table of task = positive number of steps")
    try:
        per_task = {validate_task(k): v for k, v in per_task_raw.items()}
    except ValueError as exc:
        raise ConfigError(f"steps_per_task: {exc}") from None

    base = raw.get("config", {})
    if not isinstance(base, dict):
        raise ConfigError("config: expected a table of RunConfig fields")
    axes_raw = raw.get("axes", {})
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise ConfigError("axes: a grid needs at least one axis")
    axes: dict[str, tuple[Any, ...]] = {}
    for k, values in axes_raw.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"axes.{k}: expected a non-empty list of values")
        axes[_axis_path(k)] = tuple(values)
    paths = list(axes)

    excludes: list[dict[str, Any]] = []
    for i, rule in enumerate(raw.get("exclude", [])):
        if not isinstance(rule, dict) or not rule:
            raise ConfigError(f"exclude[{i}]: expected a table of axis = value")
        excludes.append({_axis_path(k, f"exclude[{i}]"): v for k, v in rule.items()})

    base_data = merge_config(_DEFAULTS, base)
    cells: dict[str, Cell] = {}
    for combo in itertools.product(*axes.values()):
        data = copy.deepcopy(base_data)
        for path, value in zip(paths, combo, strict=True):
            _set(data, path, value)
        if any(_matches(data, rule) for rule in excludes):
            continue
        try:
            data = _canonical(data, [*paths, "demos"])
            cfg = check_config(from_dict(RunConfig, data))
        except ConfigError as exc:
            where = ", ".join(f"{COMMON_FIELDS.get(p, p)}={v}" for p, v in zip(paths, combo, strict=True))
            raise ConfigError(f"cell {where}: {exc}") from None
        cfg = replace(cfg, steps=int(per_task.get(cfg.task, steps)))
        cell = Cell(variant=_variant(cfg, paths), config=cfg)
        cells.setdefault(cell.id, cell)
    if not cells:
        raise ConfigError("exclude: every cell is excluded")
    unknown_tasks = sorted(set(per_task) - {c.config.task for c in cells.values()})
    if unknown_tasks:
        raise ConfigError(f"steps_per_task.{unknown_tasks[0]}: not a task of this grid")

    report = raw.get("report", {})
    variants = tuple(dict.fromkeys(c.variant for c in cells.values()))
    reference = report.get("reference")
    if reference is not None and reference not in variants:
        raise ConfigError(f"report.reference: {reference!r} is not a variant of this grid ({', '.join(variants)})")
    figures = []
    for i, fig in enumerate(report.get("figures", [])):
        chosen = tuple(fig.get("variants", ()))
        bad = [v for v in chosen if v not in variants]
        if bad:
            raise ConfigError(f"report.figures[{i}].variants: {bad[0]!r} is not a variant of this grid")
        if not isinstance(fig.get("name"), str) or not fig["name"].isidentifier():
            raise ConfigError(f"report.figures[{i}].name: a file name of letters, digits and _")
        figures.append(FigureSpec(name=fig["name"], title=str(fig.get("title", fig["name"])), variants=chosen))
    return GridSpec(
        name=name,
        description=str(raw.get("description", "")),
        cells=tuple(cells.values()),
        axes=axes,
        reference=reference,
        figures=tuple(figures),
    )


def load_grid(path: Path) -> GridSpec:
    if not path.is_file():
        raise ConfigError(f"GRID: no such file {path}")
    try:
        return parse_grid(path.read_text(), str(path))
    except ConfigError as exc:
        raise ConfigError(f"GRID: {path}: {exc}") from None
