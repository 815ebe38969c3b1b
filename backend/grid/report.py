"""``ailp grid report``: a grid's results as IQM curves and performance profiles (PNG), markdown
tables of the IQM [95 % CI] of the area under each cell's curve (the headline) and of its final
score per variant, the probability of improvement of the reference variant over every other on
both, the time to a success threshold and the collapses after it, each task's start after
pre-training, the SAC budget rule, the compute spent, and, plainly, the cells that are missing.

The report folder also receives a copy of the grid record and of every cell's result and
sittings files, in the results folder's own layout, so that ``ailp grid report`` can rebuild the
report from a committed report folder alone.
"""

from __future__ import annotations

import json
import shutil
import zlib
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from backend.grid import stability
from backend.grid.cell import RESULT_NAME, SITTINGS_NAME
from backend.grid.plots import Curve, Profile, aggregate_figure, improvement_figure, per_task_figure, profile_figure
from backend.grid.results import (
    METRIC_LABELS,
    METRICS,
    SUMMARY_LABELS,
    CellState,
    GridData,
    Summary,
    load_grid_results,
)
from backend.grid.runner import CELLS_DIR, GRID_NAME, SITTINGS_LOG
from backend.grid.stats import Estimate, improvement_estimate, iqm_estimate
from backend.learner.algorithms import method_info
from backend.learner.config import Method

_PRETTY = {
    "demos": lambda v: f"{v} demo" + ("" if v == "1" else "s"),
    "demo_kind": lambda v: f"{v} demos",
    "prefs_per_round": lambda v: f"{v} prefs/round",
    "alpha": lambda v: f"α = {v}",
    "pref_loss": lambda v: f"{v} loss",
    "log_pi": lambda v: "log π in R" if v == "True" else "no log π",
    "teacher": lambda v: f"{v} teacher",
}


def variant_label(variant: str) -> str:
    """``ailp demos=1 alpha=10.0`` -> ``AILP, 1 demo, α = 10.0``."""
    method, *parts = variant.split(" ")
    words = [method_info(Method(method)).label]
    for p in parts:
        k, v = p.split("=", 1)
        words.append(_PRETTY.get(k, lambda v, k=k: f"{k} = {v}")(v))
    return ", ".join(words)


class _Draws:
    """Bootstrap generators keyed by what they estimate. An interval then depends only on its own
    data and the report's seed, not on what else the report computed first: adding one variant's
    cells leaves every other variant's intervals as they were, and a curve drawn in two figures
    gets the same band in both."""

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def __call__(self, *key: object) -> np.random.Generator:
        return np.random.default_rng([self.seed, zlib.crc32("\x1f".join(map(str, key)).encode())])


def _copy_inputs(results: Path, out: Path) -> None:
    if results.resolve() == out.resolve():
        return
    shutil.copy2(results / GRID_NAME, out / GRID_NAME)
    if (results / SITTINGS_LOG).is_file():
        shutil.copy2(results / SITTINGS_LOG, out / SITTINGS_LOG)
    for name in (RESULT_NAME, SITTINGS_NAME):
        for f in (results / CELLS_DIR).glob(f"**/{name}"):
            dest = out / f.relative_to(results)
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(f, dest)


def _first_full_success(data: GridData, task: str) -> list[int | None]:
    """Per SAC seed on the task, the first learning step with 100 % evaluation success."""
    firsts: list[int | None] = []
    for c in data.cells:
        if c.task != task or not c.variant.startswith("sac") or c.result is None:
            continue
        hit = [int(p["step"]) for p in c.result["curve"] if p.get("success") == 1.0]
        firsts.append(min(hit) if hit else None)
    return firsts


def _budget_lines(data: GridData) -> list[str]:
    lines = [
        "| task | budget (learning steps) | SAC seeds with 100 % success by then | first 100 % of each SAC seed |",
        "|---|---|---|---|",
    ]
    for t in data.tasks:
        firsts = _first_full_success(data, t)
        budget = data.budget(t)
        by = sum(1 for f in firsts if f is not None and f <= budget)
        shown = ", ".join(f"{f:,}" if f is not None else "never" for f in firsts) or "no SAC cell done"
        lines.append(f"| {t} | {budget:,} | {by} of {len(firsts)} | {shown} |")
    return lines


def _compute_lines(data: GridData, results: Path) -> list[str]:
    per_machine: dict[str, float] = defaultdict(float)
    for c in data.cells:
        for s in (c.result or {}).get("sittings", []):
            flags = ", ".join(s.get("cpu_flags", [])) or "no flags"
            key = f"{s.get('cpu')} ({flags}), {s.get('threads')} thread(s) per cell"
            per_machine[key] += float(s.get("seconds", 0.0))
    lines = [f"- {h / 3600:.1f} cell-hours on {k}" for k, h in sorted(per_machine.items())]
    log = results / SITTINGS_LOG
    if log.is_file():
        for line in log.read_text().splitlines():
            s = json.loads(line)
            lines.append(
                f"- sitting {s['started']} → {s['ended']}: {s['wall_seconds'] / 3600:.2f} h wall-clock on "
                f"{s['cluster_cpus']:g} CPUs ({s['cpu']}, {', '.join(s['cpu_flags'])}); "
                f"{s['finished_here']} cell(s) finished"
            )
    return lines or ["- no finished cell yet"]


def _table(data: GridData, draws: _Draws, reps: int, how: Summary) -> tuple[list[str], dict[str, Any]]:
    what = SUMMARY_LABELS[how]
    lines = [
        "| variant | done cells | tasks | "
        + " | ".join(f"IQM {what}, {METRIC_LABELS[m]} [95 % CI]" for m in METRICS)
        + " |",
        "|---|---|---|" + "---|" * len(METRICS),
    ]
    summary: dict[str, Any] = {}
    for v in data.variants:
        total = sum(1 for c in data.cells if c.variant == v)
        done = sum(1 for c in data.cells if c.variant == v and c.done)
        cols: list[str] = []
        entry: dict[str, Any] = {"done": done, "cells": total}
        for m in METRICS:
            scores = data.summaries(v, m, how)
            if scores:
                e = iqm_estimate(scores, draws(how.value, v, m), reps)
                cols.append(str(e))
                entry[m] = [e.value, e.low, e.high]
            else:
                cols.append("–")
        tasks = len(data.tasks_with(v, "success"))
        lines.append(f"| {variant_label(v)} | {done}/{total} | {tasks}/{len(data.tasks)} | " + " | ".join(cols) + " |")
        summary[v] = entry
    return lines, summary


def _improvement(data: GridData, draws: _Draws, reps: int, how: Summary) -> tuple[list[str], dict[str, Any]]:
    ref = data.record.get("reference")
    if not ref:
        return ["No reference variant is named in the grid file (`report.reference`)."], {}
    what = SUMMARY_LABELS[how]
    lines = [
        "| Y | tasks | " + " | ".join(f"P(X > Y), {what}, {METRIC_LABELS[m]}" for m in METRICS) + " |",
        "|---|---|" + "---|" * len(METRICS),
    ]
    summary: dict[str, Any] = {}
    for v in data.variants:
        if v == ref:
            continue
        cols, entry = [], {}
        shared = [t for t in data.tasks_with(ref, "success") if t in data.tasks_with(v, "success")]
        for m in METRICS:
            tasks = [t for t in shared if t in data.tasks_with(ref, m) and t in data.tasks_with(v, m)]
            if not tasks:
                cols.append("–")
                continue
            x, y = data.summaries(ref, m, how, tasks), data.summaries(v, m, how, tasks)
            # The final scores' draws keep the key they had before the area was added.
            key = ("improvement", ref, v, m) if how is Summary.FINAL else ("improvement", how.value, ref, v, m)
            e = improvement_estimate(x, y, draws(*key), reps)
            cols.append(str(e))
            entry[m] = [e.value, e.low, e.high]
        lines.append(f"| {variant_label(v)} | {len(shared)} | " + " | ".join(cols) + " |")
        summary[v] = entry
    return lines, summary


def _reach_lines(data: GridData) -> tuple[list[str], dict[str, Any]]:
    """Time to the threshold, and collapse after it, per variant and task, then per variant."""
    th = f"{stability.THRESHOLD:g}"
    lines = [
        f"Learning steps to the first evaluation with success ≥ {th}, and to the first that stays ≥ {th} "
        f"for the next {stability.STABLE_AFTER} evaluations too: the median over seeds, a cell that never did "
        f"counting as later than any that did (so the median is *never* when most cells never did). "
        f"Collapsed: reached ≥ {th} at some evaluation and ended the budget below {stability.COLLAPSED_BELOW:g}.",
        "",
        f"| variant | task | first ≥ {th}: median (never) | stably ≥ {th}: median (never) | collapsed |",
        "|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {}
    totals = []
    for v in data.variants:
        reached = fell = cells = 0
        for t in data.tasks:
            done = data.of(v, t)
            if not done:
                continue
            first = stability.Reach([_steps(c, stability.first_reach(c.points("success"), c.last)) for c in done])
            stable = stability.Reach(
                [_steps(c, stability.first_reach(c.points("success"), c.last, stable=True)) for c in done]
            )
            down = sum(stability.collapsed(c.points("success"), c.last) for c in done)
            up = len(done) - first.never
            lines.append(f"| {variant_label(v)} | {t} | {first} | {stable} | {down} of {up} that reached it |")
            summary.setdefault(v, {})[t] = {
                "first": list(first.steps), "stable": list(stable.steps), "collapsed": down, "reached": up,
            }  # fmt: skip
            reached, fell, cells = reached + up, fell + down, cells + len(done)
        if cells:
            share = f"{fell / reached:.0%}" if reached else "–"
            totals.append(f"| {variant_label(v)} | {cells} | {reached} | {fell} | {share} |")
    lines += [
        "",
        "Collapse per variant, over its tasks:",
        "",
        f"| variant | done cells | reached ≥ {th} | then collapsed | share of those that reached |",
        "|---|---|---|---|---|",
        *totals,
    ]
    return lines, summary


def _steps(cell: CellState, index: int | None) -> int | None:
    return None if index is None else index * cell.eval_interval


def _start_lines(data: GridData) -> tuple[list[str], dict[str, Any]]:
    """Each task's success at learning step 0: the pre-trained policy, before any feedback."""
    lines = [
        "Success at learning step 0, after reward-free pre-training and before any reward learning, over every "
        f"done cell of the task (SAC's included). A task whose cells succeed {stability.WEAK_START:g} of the time "
        "or more on average there is **weak evidence**: a method can score on it by keeping what pre-training "
        "gave, without learning from the teacher.",
        "",
        "| task | cells | mean success at step 0 | range | evidence |",
        "|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {}
    for t in data.tasks:
        starts = [p for c in data.cells if c.task == t and c.done and (p := c.points("success").get(0)) is not None]
        if not starts:
            continue
        mean = float(np.mean(starts))
        weak = mean >= stability.WEAK_START
        lines.append(
            f"| {t} | {len(starts)} | {mean:.2f} | {min(starts):.1f}–{max(starts):.1f} | "
            + ("**weak: the pre-trained policy already succeeds**" if weak else "learned")
            + " |"
        )
        summary[t] = {"mean": mean, "min": min(starts), "max": max(starts), "weak": weak}
    return lines, summary


def _profiles(data: GridData, variants: list[str], draws: _Draws, reps: int) -> dict[str, list[Profile]]:
    """Per metric, each variant's performance profile of the area under its cells' curves."""
    out: dict[str, list[Profile]] = {}
    for m in METRICS:
        scores = {v: data.summaries(v, m, Summary.AREA) for v in variants}
        top = max((float(np.max(np.concatenate(s))) for s in scores.values() if s), default=1.0)
        taus = np.linspace(0.0, 1.0 if m == "success" else max(1.0, top * 1.05), 101)
        out[m] = [
            Profile(variant_label(v), taus, *stability.profile_band(s, taus, draws("profile", v, m), reps))
            for v, s in scores.items()
            if s
        ]
    return out


def _curves(data: GridData, variants: list[str], draws: _Draws, reps: int) -> dict[str, list[Curve]]:
    axis = data.axis()
    out: dict[str, list[Curve]] = {}
    for m in METRICS:
        out[m] = []
        for v in variants:
            xs: list[float] = []
            ests: list[Estimate] = []
            for x, index in axis:
                scores = data.scores_at(v, m, index)
                if scores and len(scores) == len(data.tasks_with(v, m)):
                    xs.append(x)
                    ests.append(iqm_estimate(scores, draws("curve", v, m, x), reps))
            if xs:
                # Say what each curve stands on: a half-filled grid compares unequal sets.
                runs, tasks = sum(1 for c in data.cells if c.variant == v and c.done), len(data.tasks_with(v, m))
                label = f"{variant_label(v)} ({runs} run{'s' * (runs != 1)}, {tasks} task{'s' * (tasks != 1)})"
                out[m].append(Curve(label, xs, ests))
    return out


def _per_task(data: GridData, draws: _Draws, reps: int) -> dict[tuple[str, str], list[Curve]]:
    panels: dict[tuple[str, str], list[Curve]] = {}
    for m in METRICS:
        for t in data.tasks:
            n, iv = data.budget(t) // data.interval(t), data.interval(t)
            for v in data.variants:
                cells = data.of(v, t)
                xs, ests = [], []
                for k in range(n + 1):
                    vals = [x for c in cells if (x := c.points(m).get(k)) is not None]
                    if vals and len(vals) == len(cells):
                        # The mean over seeds (a single task's IQM of 3 runs trims none).
                        e = iqm_estimate([np.array(vals)], draws("task", v, m, t, k), reps)
                        xs.append(float(k * iv))
                        ests.append(Estimate(float(np.mean(vals)), e.low, e.high))
                if xs:
                    panels.setdefault((m, t), []).append(Curve(variant_label(v), xs, ests))
    return panels


def _missing_lines(data: GridData) -> list[str]:
    missing = [c for c in data.cells if not c.done]
    if not missing:
        return [f"All {len(data.cells)} cells are done."]
    lines = [
        f"**{len(missing)} of {len(data.cells)} cells are missing**; every figure and table above uses only "
        "the done cells, so a variant with missing cells is estimated from fewer runs (its row says how many).",
        "",
    ]
    for c in missing:
        state = f"partial: checkpoint at {c.reached:,} environment steps" if c.reached else "no checkpoint yet"
        lines.append(f"- `{c.id}` ({c.steps:,} learning steps): {state}")
    return lines


def write_report(results: Path, out: Path, reps: int = 2000, seed: int = 0) -> dict[str, Any]:
    """Write ``report.md``, one PNG of curves and one of performance profiles per figure of the
    grid file (or of every variant), ``per_task.png`` and ``improvement.png`` into ``out``;
    returns the tables as a dict (also ``summary.json``)."""
    data = load_grid_results(results)
    out.mkdir(parents=True, exist_ok=True)
    _copy_inputs(results, out)
    draws = _Draws(seed)
    fraction = not data.same_budgets()
    budgets = ", ".join(f"{t} {data.budget(t):,}" for t in data.tasks)
    seeds = len({c.seed for c in data.cells})
    subtitle = f"IQM over {len(data.tasks)} task(s) × {seeds} seed(s); budgets: {budgets} learning steps"
    figures = data.record.get("figures") or [{"name": "all_variants", "title": data.name, "variants": []}]
    images = []
    for fig in figures:
        variants = fig["variants"] or data.variants
        curves = _curves(data, variants, draws, reps)
        if any(curves.values()):
            aggregate_figure(out / f"{fig['name']}.png", fig["title"], curves, fraction, subtitle)
            images.append((fig["title"], f"{fig['name']}.png"))
        profiles = _profiles(data, variants, draws, reps)
        if any(profiles.values()):
            name = f"{fig['name']}_profile.png"
            profile_figure(out / name, f"{fig['title']}: area under the curve", profiles, subtitle)
            images.append((f"{fig['title']}: performance profiles of the area under the curve", name))
    panels = _per_task(data, draws, reps)
    metrics_drawn = [m for m in METRICS if any(k[0] == m for k in panels)]
    if panels:
        per_task_figure(out / "per_task.png", panels, data.tasks, metrics_drawn)
        images.append(("Per task", "per_task.png"))

    area, area_summary = _table(data, draws, reps, Summary.AREA)
    table, final = _table(data, draws, reps, Summary.FINAL)
    poi_area, improvement_area = _improvement(data, draws, reps, Summary.AREA)
    poi, improvement = _improvement(data, draws, reps, Summary.FINAL)
    reach, reach_summary = _reach_lines(data)
    start, start_summary = _start_lines(data)
    ref = data.record.get("reference")
    poi_intro = (
        [
            f"P(X > Y): the probability that a run of **{variant_label(ref)}** (X) scores higher than a run of Y "
            "on the same task, averaged over the tasks both have, with a 95 % stratified-bootstrap CI. "
            "0.5 is a tie; a CI that includes 0.5 shows no clear difference.",
            "",
        ]
        if ref
        else []
    )
    drawn = {
        variant_label(v): {m: Estimate(*vals) for m, vals in entry.items()}
        for v, entry in improvement_area.items()
        if entry
    }
    if ref and drawn:
        area_label = SUMMARY_LABELS[Summary.AREA]
        improvement_figure(out / "improvement.png", variant_label(ref), drawn, list(METRICS), area_label)
        poi_area += ["", f"![Probability of improvement of {variant_label(ref)}](improvement.png)"]
    done = sum(1 for c in data.cells if c.done)
    md = [
        f"# Grid `{data.name}`: {done} of {len(data.cells)} cells done",
        "",
        data.record.get("description", "").strip(),
        "",
        f"Scores are evaluations of {data.eval_episodes()} rollouts (success: the task's criterion met "
        "during the episode; normalised return: the episode's return over the scripted expert's mean return, "
        "which can exceed 1 because that expert is not return-optimal), aggregated as the interquartile mean "
        f"(IQM) over tasks and seeds with 95 % stratified-bootstrap confidence intervals ({reps} resamples; "
        "Agarwal et al. 2021). Pre-training steps are not counted. The headline is the **area under the "
        "curve**: each cell's mean over every evaluation of its budget, learning step 0 included, because "
        "neighbouring evaluations swing by 0.5 and more, so that the last one alone is mostly noise. The final "
        "score stands beside it.",
        "",
        "## Area under the curve",
        "",
        *area,
        "",
        "## Final performance",
        "",
        *table,
        "",
        "## Probability of improvement",
        "",
        *poi_intro,
        "Of the area under the curve:",
        "",
        *poi_area,
        "",
        "Of the final score:",
        "",
        *poi,
        "",
        "## Reaching the threshold, and keeping it",
        "",
        *reach,
        "",
        "## Start: what pre-training alone gives",
        "",
        *start,
        "",
        "## Budgets: the steps SAC on the true reward needs",
        "",
        *_budget_lines(data),
        "",
        "## Figures",
        "",
        *[f"### {title}\n\n![{title}]({name})\n" for title, name in images],
        "## Missing cells",
        "",
        *_missing_lines(data),
        "",
        "## Compute",
        "",
        *_compute_lines(data, results),
        "",
        f"Regenerate with `ailp grid report {out} --out {out}` (this folder holds every result it used).",
        "",
    ]
    (out / "report.md").write_text("\n".join(md))
    summary = {
        "grid": data.name,
        "done": done,
        "cells": len(data.cells),
        "area": area_summary,
        "final": final,
        "improvement_area": improvement_area,
        "improvement": improvement,
        "reach": reach_summary,
        "start": start_summary,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary
