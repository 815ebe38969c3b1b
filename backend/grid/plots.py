"""The report's figures (matplotlib, drawn off-screen): IQM curves with confidence bands in the
style of paper Figures 2, 3 and 5, per-task mean curves, performance profiles and the
probability of improvement."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display; chosen before pyplot is imported
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.figure import Figure

from backend.grid.results import METRIC_LABELS
from backend.grid.stats import Estimate


@dataclass(frozen=True)
class Curve:
    label: str
    x: Sequence[float]
    estimates: Sequence[Estimate]


@dataclass(frozen=True)
class Profile:
    """A performance profile: per threshold τ, the fraction of runs above it, with its band."""

    label: str
    taus: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray


def _x_label(fraction: bool) -> str:
    return "learning steps (% of each task's budget)" if fraction else "learning environment steps"


def _x(values: Sequence[float], fraction: bool) -> list[float]:
    return [v * 100 for v in values] if fraction else list(values)


def _panel(ax: plt.Axes, curves: Sequence[Curve], metric: str, fraction: bool, ylabel: str) -> None:
    for i, c in enumerate(curves):
        color = f"C{i}"
        x = _x(c.x, fraction)
        ax.plot(x, [e.value for e in c.estimates], color=color, label=c.label, marker="o", markersize=3)
        ax.fill_between(x, [e.low for e in c.estimates], [e.high for e in c.estimates], color=color, alpha=0.18)
    ax.set_xlabel(_x_label(fraction))
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if metric == "success":
        ax.set_ylim(-0.03, 1.03)
    if not fraction:
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1000:g}k"))


def aggregate_figure(path: Path, title: str, curves: dict[str, list[Curve]], fraction: bool, subtitle: str) -> None:
    """One panel per metric: the IQM over tasks and seeds, with its 95 % stratified-bootstrap band."""
    fig, panels = _metric_row([m for m in curves if curves[m]])
    for ax, m in panels:
        _panel(ax, curves[m], m, fraction, f"IQM {METRIC_LABELS[m]}")
        ax.set_title(f"IQM {METRIC_LABELS[m]} (95 % CI)", fontsize=10)
    _save_row(fig, panels, path, f"{title}\n{subtitle}")


def _metric_row(metrics: list[str]) -> tuple[Figure, list[tuple[plt.Axes, str]]]:
    """A figure of one panel per metric, side by side."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(6.2 * len(metrics), 4.6), squeeze=False)
    return fig, list(zip(axes[0], metrics, strict=True))


def _save_row(fig: Figure, panels: list[tuple[plt.Axes, str]], path: Path, title: str) -> None:
    """The first panel's legend under the row, the title above it; written and closed."""
    handles, labels = panels[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), frameon=False, fontsize=9)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.1 if len(labels) <= 4 else 0.16, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def per_task_figure(
    path: Path, panels: dict[tuple[str, str], list[Curve]], tasks: list[str], metrics: list[str]
) -> None:
    """Rows: metrics; columns: tasks; each variant's mean over seeds with a 95 % bootstrap band."""
    fig, axes = plt.subplots(len(metrics), len(tasks), figsize=(5.2 * len(tasks), 3.8 * len(metrics)), squeeze=False)
    for r, m in enumerate(metrics):
        for c, t in enumerate(tasks):
            ax = axes[r][c]
            _panel(ax, panels.get((m, t), []), m, False, f"mean {METRIC_LABELS[m]}")
            ax.set_title(f"{t}: {METRIC_LABELS[m]}", fontsize=10)
    handles: list[Artist] = []
    labels: list[str] = []
    for row in axes:
        for ax in row:
            h, lab = ax.get_legend_handles_labels()
            if len(lab) > len(labels):
                handles, labels = h, lab
    fig.legend(handles, labels, loc="lower center", ncol=min(4, max(1, len(labels))), frameon=False, fontsize=9)
    fig.suptitle("Per task: mean over seeds (95 % bootstrap CI)", fontsize=11)
    fig.tight_layout(rect=(0, 0.08 if len(labels) <= 4 else 0.13, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def profile_figure(path: Path, title: str, profiles: dict[str, list[Profile]], subtitle: str) -> None:
    """rliable's performance profiles, one panel per metric: the fraction of runs whose area under
    the curve exceeds τ, with its 95 % stratified-bootstrap band; a curve above another is better
    at every threshold."""
    fig, panels = _metric_row([m for m in profiles if profiles[m]])
    for ax, m in panels:
        for i, p in enumerate(profiles[m]):
            ax.plot(p.taus, p.fraction, color=f"C{i}", label=p.label)
            ax.fill_between(p.taus, p.low, p.high, color=f"C{i}", alpha=0.18)
        ax.set_xlabel(f"τ: area under the curve, {METRIC_LABELS[m]}")
        ax.set_ylabel("fraction of runs with a score > τ")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.set_title(f"Performance profile, {METRIC_LABELS[m]} (95 % CI)", fontsize=10)
    _save_row(fig, panels, path, f"{title}\n{subtitle}")


def improvement_figure(
    path: Path, reference: str, rows: dict[str, dict[str, Estimate]], metrics: list[str], score: str
) -> None:
    """rliable's probability-of-improvement plot: P(reference > Y) with its 95 % CI per Y, on
    ``score`` (what each run's curve is reduced to)."""
    names = list(rows)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.6 * len(metrics), 0.6 * len(names) + 1.6), squeeze=False)
    for ax, m in zip(axes[0], metrics, strict=True):
        for i, n in enumerate(names):
            e = rows[n].get(m)
            if e is None:
                continue
            ax.plot([e.low, e.high], [i, i], color="C0", linewidth=6, alpha=0.35, solid_capstyle="butt")
            ax.plot([e.value], [i], marker="|", color="C0", markersize=14, markeredgewidth=2)
        ax.axvline(0.5, color="grey", linestyle="--", linewidth=1)
        ax.set_xlim(-0.02, 1.02)
        ax.set_yticks(range(len(names)), names if m == metrics[0] else [""] * len(names))
        ax.invert_yaxis()
        ax.set_xlabel(f"P({reference} > Y), {score}, {METRIC_LABELS[m]}")
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(f"Probability of improvement of {reference} (95 % CI; 0.5: no difference)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
