"""Does learning stay where it was? One grid variant's cells against an earlier run's, seed by
seed, over the first N learning steps: the area under the success and normalised-return curves
(``backend.grid.stability.area``: the mean over every evaluation, learning step 0 included) and
the success at step N.

    python bench/learning_check.py                       # issue 24's check (the defaults)
    python bench/learning_check.py --new runs/grids/speed-check/cells/button-press/ailp_demos=1 \
        --old docs/results/fig2-reduced/cells/button-press/ailp_demos=1 --steps 20000
    python bench/learning_check.py --new A --new B --old C --old D   # several sittings a side

The check passes when the new seeds' mean of each figure lies in [min, max] of the old seeds'
figures: with 3 seeds whose curves swing by 0.5-1.0 between evaluations, a range is all that a
check this size can test. Each new seed's own place in that range is printed beside it.
Beside the range, an exact permutation test of the difference of the means (every split of the
pooled seeds into two groups of the same sizes) says how often seed noise alone parts the two
sides that far: two-sided by default, one-sided with ``--alternative less`` (new below old) or
``greater`` for a confirmatory test stated in advance. It is reported; the pass rule stays the
range.
Prints a table, appends a JSON entry to ``bench/results/learning_check.json``, and exits 1 if
the check fails.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from results_log import append_entry  # noqa: E402

from backend.grid.stability import area  # noqa: E402

FIGURES = ("success_auc", "return_auc", "final_success")


def seed_figures(result: dict[str, Any], steps: int) -> dict[str, float] | None:
    """The figures of one cell over learning steps 0..steps, or None if its curve is shorter."""
    curve = result["curve"]
    interval = curve[1]["step"] - curve[0]["step"] if len(curve) > 1 else steps
    last = steps // interval
    success = {p["step"] // interval: p["success"] for p in curve if p["step"] <= steps}
    ret = {p["step"] // interval: p["normalized_return"] for p in curve if p["step"] <= steps}
    s_auc, r_auc = area(success, last), area(ret, last)
    if s_auc is None or r_auc is None:
        return None
    return {"success_auc": s_auc, "return_auc": r_auc, "final_success": success[last]}


ALTERNATIVES = ("two-sided", "less", "greater")


def permutation_p(a: list[float], b: list[float], alternative: str = "two-sided") -> float:
    """Exact permutation p-value of d = mean(b) - mean(a): the share of the splits of the pooled
    values into groups of len(a) and len(b) whose d is at least as extreme as the observed one,
    in |d| (two-sided), downwards (``less``: b below a) or upwards (``greater``)."""
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative must be one of {ALTERNATIVES}, not {alternative!r}")

    def statistic(d: float) -> float:
        return abs(d) if alternative == "two-sided" else -d if alternative == "less" else d

    pooled, n = [*a, *b], len(a)
    observed = statistic(sum(b) / len(b) - sum(a) / n)
    total, extreme = 0, 0
    for idx in itertools.combinations(range(len(pooled)), n):
        chosen = set(idx)
        ga = [pooled[i] for i in idx]
        gb = [v for i, v in enumerate(pooled) if i not in chosen]
        total += 1
        # The tolerance keeps the observed split itself counted despite rounding of the sums.
        extreme += statistic(sum(gb) / len(gb) - sum(ga) / n) >= observed - 1e-12
    return extreme / total


def load(variant_dirs: list[Path], steps: int) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    files = sorted(f for d in variant_dirs for f in d.glob("seed-*/result.json"))
    for f in files:
        if f.parent.name in out:
            raise SystemExit(f"{f}: {f.parent.name} is in more than one folder of the same side")
        result = json.loads(f.read_text())
        figures = seed_figures(result, steps)
        if figures is None:
            print(f"{f}: its curve does not reach {steps} learning steps; left out", file=sys.stderr)
            continue
        sitting = result["sittings"][0] if result.get("sittings") else {}
        out[f.parent.name] = {**figures, "cpu": sitting.get("cpu"), "cpu_flags": sitting.get("cpu_flags")}
    return out


def _shown(path: Path) -> str:
    path = path.resolve()
    return str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--new", type=Path, action="append", help="a variant's cells folder (repeat for several sittings)")
    p.add_argument("--old", type=Path, action="append", help="the same, for the cells compared against")
    p.add_argument("--steps", type=int, default=20000, help="learning steps compared (from step 0)")
    p.add_argument("--label", default="", help="what the new cells are (the code they ran)")
    p.add_argument("--alternative", choices=ALTERNATIVES, default="two-sided",
                   help="the permutation test's direction: new below old (less), above (greater)")  # fmt: skip
    p.add_argument("--out", type=Path, default=ROOT / "bench/results/learning_check.json")
    args = p.parse_args()
    args.new = args.new or [ROOT / "docs/results/speed-check/cells/button-press/ailp_demos=1"]
    args.old = args.old or [ROOT / "docs/results/fig2-reduced/cells/button-press/ailp_demos=1"]
    for flag, dirs in (("--new", args.new), ("--old", args.old)):
        for d in dirs:
            if not d.is_dir():
                p.error(f"{flag}: {d} is not a folder")
    if args.steps <= 0:
        p.error("--steps: must be positive")
    old, new = load(args.old, args.steps), load(args.new, args.steps)
    if not old or not new:
        p.error("--old and --new each need at least one cell that reaches --steps")
    ranges = {k: (min(s[k] for s in old.values()), max(s[k] for s in old.values())) for k in FIGURES}
    print(f"{'':16s}" + "".join(f"{k:>15s}" for k in FIGURES))
    for name, figs in [*(("old " + k, v) for k, v in old.items()), *(("new " + k, v) for k, v in new.items())]:
        print(f"{name:16s}" + "".join(f"{figs[k]:15.3f}" for k in FIGURES))
    print(f"{'old range':16s}" + "".join(f"{f'[{lo:.2f}, {hi:.2f}]':>15s}" for lo, hi in ranges.values()))
    within = {s: all(ranges[k][0] <= f[k] <= ranges[k][1] for k in FIGURES) for s, f in new.items()}
    mean = {k: {"old": sum(v[k] for v in old.values()) / len(old), "new": sum(v[k] for v in new.values()) / len(new)}
            for k in FIGURES}  # fmt: skip
    p_value = {k: permutation_p([v[k] for v in old.values()], [v[k] for v in new.values()], args.alternative)
               for k in FIGURES}  # fmt: skip
    for k in FIGURES:
        print(f"mean {k}: old {mean[k]['old']:.3f}, new {mean[k]['new']:.3f}, "
              f"permutation p ({args.alternative}) = {p_value[k]:.3f} "
              f"({len(old)} old, {len(new)} new seeds)")  # fmt: skip
    print("each new seed within the old range: " + ", ".join(f"{s} {'yes' if w else 'no'}" for s, w in within.items()))
    passed = {k: ranges[k][0] <= mean[k]["new"] <= ranges[k][1] for k in FIGURES}
    print("new mean within the old range: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in passed.items()))
    entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "label": args.label, "steps": args.steps,
             "old_dirs": [_shown(d) for d in args.old], "new_dirs": [_shown(d) for d in args.new],
             "old": old, "new": new, "old_range": ranges, "mean": mean, "permutation_p": p_value,
             "alternative": args.alternative, "seed_within": within, "mean_within": passed}  # fmt: skip
    append_entry(args.out, entry)
    print(f"appended to {args.out}")
    return 0 if all(passed.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
