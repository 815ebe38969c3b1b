"""Does learning stay where it was? One grid variant's cells against an earlier run's, seed by
seed, over the first N learning steps: the area under the success and normalised-return curves
(``backend.grid.stability.area``: the mean over every evaluation, learning step 0 included) and
the success at step N.

    python bench/learning_check.py                       # issue 24's check (the defaults)
    python bench/learning_check.py --new runs/grids/speed-check/cells/button-press/ailp_demos=1 \
        --old docs/results/fig2-reduced/cells/button-press/ailp_demos=1 --steps 20000

The check passes when the new seeds' mean of each figure lies in [min, max] of the old seeds'
figures: with 3 seeds whose curves swing by 0.5-1.0 between evaluations, a range is all that a
check this size can test. Each new seed's own place in that range is printed beside it.
Prints a table, appends a JSON entry to ``bench/results/learning_check.json``, and exits 1 if
the check fails.
"""

from __future__ import annotations

import argparse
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


def load(variant_dir: Path, steps: int) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for f in sorted(variant_dir.glob("seed-*/result.json")):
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
    p.add_argument("--new", type=Path, default=ROOT / "docs/results/speed-check/cells/button-press/ailp_demos=1")
    p.add_argument("--old", type=Path, default=ROOT / "docs/results/fig2-reduced/cells/button-press/ailp_demos=1")
    p.add_argument("--steps", type=int, default=20000, help="learning steps compared (from step 0)")
    p.add_argument("--label", default="", help="what the new cells are (the code they ran)")
    p.add_argument("--out", type=Path, default=ROOT / "bench/results/learning_check.json")
    args = p.parse_args()
    for flag, d in (("--new", args.new), ("--old", args.old)):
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
    for k in FIGURES:
        print(f"mean {k}: old {mean[k]['old']:.3f}, new {mean[k]['new']:.3f}")
    print("each new seed within the old range: " + ", ".join(f"{s} {'yes' if w else 'no'}" for s, w in within.items()))
    passed = {k: ranges[k][0] <= mean[k]["new"] <= ranges[k][1] for k in FIGURES}
    print("new mean within the old range: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in passed.items()))
    entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), "label": args.label, "steps": args.steps,
             "old_dir": _shown(args.old), "new_dir": _shown(args.new), "old": old, "new": new,
             "old_range": ranges, "mean": mean, "seed_within": within, "mean_within": passed}  # fmt: skip
    append_entry(args.out, entry)
    print(f"appended to {args.out}")
    return 0 if all(passed.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
