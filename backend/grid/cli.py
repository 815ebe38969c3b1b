"""``ailp grid run`` and ``ailp grid report``: thin callers of ``runner`` and ``report``."""

from __future__ import annotations

import argparse
import importlib
import json
import signal
import sys
from pathlib import Path
from typing import Any

from backend.learner.config import ConfigError

DEFAULT_RESULTS = Path("runs/grids")
"""Results of a grid go to runs/grids/<grid name> unless --results says otherwise."""


def add_parsers(sub: Any, positive_int: Any) -> None:
    g = sub.add_parser("grid", help="run a grid of learning runs on Ray, and report it (IQM with CIs)")
    g_sub = g.add_subparsers(dest="grid_command", required=True, metavar="{run,report}")
    r = g_sub.add_parser("run", help="run every unfinished cell of a grid file (resumes interrupted ones)")
    r.add_argument("grid", metavar="GRID", help="grid file (TOML), e.g. bench/grids/fig2-reduced.toml")
    r.add_argument("--address", help="a Ray cluster to run on (default: RAY_ADDRESS, else a local Ray)")
    r.add_argument("--cpus-per-cell", type=positive_int, default=1, help="CPUs (and torch threads) per cell")
    r.add_argument("--results", type=Path, help=f"results folder (default: {DEFAULT_RESULTS}/<grid name>)")
    r.add_argument("--dry-run", action="store_true", help="print the cells and their state; run nothing")
    r.add_argument(
        "--cells",
        action="append",
        metavar="PATTERN",
        help="run only the cells whose id matches this shell-style pattern, e.g. 'window-open/sac/*' "
        "(repeatable; the results folder still describes the whole grid)",
    )
    r.add_argument("--progress-interval", type=positive_int, default=30, help="seconds between progress lines")

    p = g_sub.add_parser("report", help="IQM curves, final IQM [95%% CI] and probability of improvement")
    p.add_argument("results", metavar="DIR", type=Path, help="a grid's results folder")
    p.add_argument("--out", type=Path, help="report folder (default: DIR/report), e.g. docs/results/fig2-reduced")
    p.add_argument("--reps", type=positive_int, default=2000, help="bootstrap resamples")


def _dry_run(spec: Any, results: Path, only: set[str] | None) -> int:
    from backend.grid.runner import cell_state

    for c in spec.cells:
        print(f"{cell_state(results, c, only):8s} {c.id}  ({c.config.steps} steps)")
    return 0


GRID_PACKAGES = ("ray", "matplotlib")
"""What `ailp grid` needs beyond the teaching service: the ``grid`` extra of pyproject.toml."""


def _importable(name: str) -> bool:
    try:
        importlib.import_module(name)  # needed next anyway: the report draws, the run starts Ray
    except ImportError:
        return False
    return True


def _check_grid_extra() -> None:
    missing = [name for name in GRID_PACKAGES if not _importable(name)]
    if missing:
        raise ConfigError(
            f"ailp grid: {' and '.join(missing)} not installed; the grid's packages are an extra: "
            "scripts/setup.sh grid (or pip install -e '.[grid]')"
        )


def cmd_grid(args: argparse.Namespace) -> int:
    _check_grid_extra()
    if args.grid_command == "report":
        from backend.grid.report import write_report

        if not (args.results / "grid.json").is_file():
            raise ConfigError(f"DIR: {args.results} is not a grid's results folder (no grid.json)")
        out = args.out or args.results / "report"
        summary = write_report(args.results, out, reps=args.reps)
        print(json.dumps(summary, indent=1))
        return 0

    from backend.grid.spec import load_grid

    spec = load_grid(Path(args.grid))
    results = args.results or DEFAULT_RESULTS / spec.name
    only = None if args.cells is None else {c.id for c in spec.select(args.cells)}
    if args.dry_run:
        return _dry_run(spec, results, only)
    from backend.grid.runner import run_grid

    def interrupt(_sig: int, _frame: object) -> None:
        raise KeyboardInterrupt

    # SIGTERM (kill, a scheduler) and SIGINT even where a shell started us in the background
    # with it ignored: Ray shuts down cleanly and every cell keeps its last checkpoint.
    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, interrupt)
    outcome = run_grid(
        spec,
        Path(args.grid).read_text(),
        results,
        address=args.address,
        cpus_per_cell=args.cpus_per_cell,
        progress_interval=args.progress_interval,
        only=only,
    )
    print(f"results in {results}; report with: ailp grid report {results}", file=sys.stderr)
    return 1 if outcome.failed else 0
