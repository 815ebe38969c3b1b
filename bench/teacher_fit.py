"""How well the per-teacher noise fit (``backend/teachers/noise_fit.py`` for pairs,
``ranking_fit.py`` for rankings) recovers simulated teachers whose beta, epsilon and position
bias are known, at 50, 100 and 200 answers.

    .venv/bin/python bench/teacher_fit.py                  # writes bench/results/teacher_fit.json
    .venv/bin/python bench/teacher_fit.py --reps 20        # a quicker coverage estimate
    .venv/bin/python bench/teacher_fit.py --kind ranking   # rankings of 4: teacher_fit_ranking.json

Each answer is a pair (or a ranking of --clips clips) of true returns drawn uniformly from
[0, --spread] (button-press's returns span about 0 to 300 over a run) and judged by
``SimulatedTeacher`` with the setting's parameters. Two tables:
- one teacher per setting and size: the true value against the fitted value and its 95 % interval;
- coverage: over --reps independent teachers per setting and size, the share of 95 % intervals
  that contain the true value, with the median interval width, and the fit's time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.teachers import TeacherParams, noise_fit, ranking_fit  # noqa: E402
from backend.teachers.noise_fit import Estimate, TeacherFit  # noqa: E402
from bench.machine import machine_info  # noqa: E402

SETTINGS = {
    "stochastic": TeacherParams(beta=0.05),
    "stochastic+mistake+left": TeacherParams(beta=0.05, epsilon=0.1, position_bias=1.0),
    "oracle+mistake": TeacherParams(epsilon=0.2),
    "noisy+right": TeacherParams(beta=0.02, position_bias=-0.8),
}
SIZES = (50, 100, 200)
PARAMS = ("beta", "epsilon", "position_bias")


def _num(x: float) -> float | None:
    return None if math.isinf(x) else round(x, 4)


def _show(e: Estimate | None) -> str:
    if e is None:
        return "-"

    def f(x: float) -> str:
        return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:.3g}"

    return f"{f(e.value)} [{f(e.low)}, {f(e.high)}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=50, help="teachers per setting and size for the coverage")
    ap.add_argument("--spread", type=float, default=200.0, help="returns are uniform in [0, SPREAD]")
    ap.add_argument("--kind", choices=("preference", "ranking"), default="preference", help="pairs or rankings")
    ap.add_argument("--clips", type=int, default=4, help="clips per ranking (--kind ranking)")
    ap.add_argument("--out", type=Path, help="default: bench/results/teacher_fit.json (rankings: _ranking.json)")
    args = ap.parse_args()
    if args.reps < 1 or not args.spread > 0:
        ap.error("--reps must be >= 1 and --spread > 0")
    if not 2 <= args.clips <= 6:
        ap.error("--clips must be in [2, 6]")
    out = args.out or ROOT / f"bench/results/teacher_fit{'_ranking' if args.kind == 'ranking' else ''}.json"

    def fit_of(p: TeacherParams, n: int, seed: int) -> TeacherFit:
        """One fit, uncached, of n answers by a simulated teacher."""
        if args.kind == "ranking":
            return ranking_fit._fit(ranking_fit.simulated_rankings(p, n, args.clips, seed, args.spread), 0.95)
        return noise_fit._fit(noise_fit.simulated_pairs(p, n, seed=seed, spread=args.spread), 0.95)

    single: list[dict[str, Any]] = []
    print("one teacher per row: true value vs fitted value [95 % interval]")
    print(f"{'setting':26} {'n':>4}  {'beta':34} {'epsilon':30} {'position bias':30}")
    for name, p in SETTINGS.items():
        for n in SIZES:
            fit = fit_of(p, n, seed=n)
            row: dict[str, Any] = {"setting": name, "answers": n}
            cells = []
            for k in PARAMS:
                e, truth = getattr(fit, k), getattr(p, k)
                row[k] = {"true": _num(truth), "fit": None if e is None else [_num(e.value), _num(e.low), _num(e.high)],
                          "covered": e is not None and e.low <= truth <= e.high}  # fmt: skip
                cells.append(f"{truth:g}: {_show(e)}")
            single.append(row)
            print(f"{name:26} {n:>4}  {cells[0]:34} {cells[1]:30} {cells[2]:30}")

    coverage: list[dict[str, Any]] = []
    print(f"\ncoverage of the 95 % intervals over {args.reps} teachers each (median width)")
    for name, p in SETTINGS.items():
        for n in SIZES:
            hits, widths, seconds = np.zeros(3), [[], [], []], []  # type: ignore[var-annotated]
            for rep in range(args.reps):
                t0 = time.perf_counter()
                fit = fit_of(p, n, seed=10_000 + 1_000 * n + rep)
                seconds.append(time.perf_counter() - t0)
                for i, k in enumerate(PARAMS):
                    e, truth = getattr(fit, k), getattr(p, k)
                    if e is not None:
                        hits[i] += e.low <= truth <= e.high
                        widths[i].append(e.high - e.low)
            row = {"setting": name, "answers": n, "reps": args.reps}
            row["fit_seconds_median"] = round(float(np.median(seconds)), 3)
            for i, k in enumerate(PARAMS):
                width = _num(float(np.median(widths[i])))
                row[k] = {"coverage": round(float(hits[i] / args.reps), 3), "median_width": width}
            coverage.append(row)
            print(f"{name:26} {n:>4}  " + "  ".join(
                f"{k} {row[k]['coverage']:.2f} ({row[k]['median_width']})" for k in PARAMS
            ) + f"  fit {row['fit_seconds_median']:.2f} s")  # fmt: skip

    out.parent.mkdir(parents=True, exist_ok=True)
    result = {"machine": machine_info(), "kind": args.kind, "spread": args.spread, "single": single,
              "coverage": coverage, "command": " ".join(["bench/teacher_fit.py", *sys.argv[1:]])}  # fmt: skip
    if args.kind == "ranking":
        result["clips"] = args.clips
    out.write_text(json.dumps(result, indent=1))
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
