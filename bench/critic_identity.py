"""Does this checkout still compute what an older one did? The same short ``ailp train`` (float32,
one thread, a fixed seed) in both, then their final checkpoints compared tensor by tensor and
their evaluations point by point. Equal means bitwise equal: at a fixed thread count a float32
run is deterministic, so any difference is a difference in the arithmetic.

    python bench/critic_identity.py                     # against da22095, before issue 24's changes
    python bench/critic_identity.py --old <ref> --steps 3000

Issue 24's learning check found the member-by-member twin critic learning another curve than
the batched one; this is how the critic's forward was brought back to the batched arithmetic
and how that is checked. Appends an entry to ``bench/results/critic_identity.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from machine import machine_info
from results_log import append_entry

ROOT = Path(__file__).resolve().parent.parent

_TRAIN = """
import sys
sys.path.insert(0, sys.argv[1])
import backend.cli as cli
cli.main(sys.argv[2:])
"""


def train(checkout: Path, out: Path, args: argparse.Namespace) -> float:
    """Run the short train in ``checkout``'s code; returns its wall seconds."""
    argv = ["train", "--task", args.task, "--method", "ailp", "--demos", "1", "--seed", str(args.seed),
            "--pretrain.random-steps", str(args.pretrain), "--pretrain.entropy-steps", str(args.pretrain),
            "--steps", str(args.steps), "--eval.interval", str(args.eval_interval), "--threads", "1",
            "--precision", "float32",
            "--data-dir", str(out / "data"), "--out", str(out / "run")]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(checkout), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", _TRAIN, str(checkout), *argv], env=env, check=True, cwd=out)
    return time.perf_counter() - start


def leaves(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Every tensor and array in a checkpoint, by its path."""
    if isinstance(obj, dict):
        return {k: v for key, val in obj.items() for k, v in leaves(val, f"{prefix}/{key}").items()}
    if isinstance(obj, list | tuple):
        return {k: v for i, val in enumerate(obj) for k, v in leaves(val, f"{prefix}/{i}").items()}
    if isinstance(obj, torch.Tensor | np.ndarray):
        return {prefix: obj}
    return {}


def equal(a: Any, b: Any) -> bool:
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return a.shape == b.shape and a.dtype == b.dtype and torch.equal(a, b)
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


def evaluations(run: Path) -> list[dict[str, Any]]:
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return [{k: v for k, v in r.items() if k.startswith("eval/") or k == "step"} for r in rows
            if any(k.startswith("eval/") for k in r)]  # fmt: skip


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", default="da22095", help="the git ref compared against")
    p.add_argument("--task", default="button-press")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--pretrain", type=int, default=300, help="random and entropy pre-training steps, each")
    p.add_argument("--steps", type=int, default=1500, help="learning steps")
    p.add_argument("--eval-interval", type=int, default=250, help="learning steps between evaluations")
    p.add_argument("--out", type=Path, default=ROOT / "bench/results/critic_identity.json")
    args = p.parse_args()
    for flag in ("seed", "pretrain", "steps", "eval_interval"):
        if getattr(args, flag) < 0 or (flag in ("steps", "eval_interval") and getattr(args, flag) == 0):
            p.error(f"--{flag.replace('_', '-')}: must be positive")
    with tempfile.TemporaryDirectory(prefix="critic-identity-") as tmp:
        old_checkout = Path(tmp) / "old-checkout"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old_checkout), args.old],
                       check=True, capture_output=True)  # fmt: skip
        try:
            seconds = {}
            for side, checkout in (("old", old_checkout), ("new", ROOT)):
                (Path(tmp) / side).mkdir()
                seconds[side] = train(checkout, Path(tmp) / side, args)
            state = {s: leaves(torch.load(Path(tmp) / s / "run/checkpoint.pt", weights_only=False))
                     for s in ("old", "new")}  # fmt: skip
            evals = {s: evaluations(Path(tmp) / s / "run") for s in ("old", "new")}
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old_checkout)], check=False)
    common = sorted(set(state["old"]) & set(state["new"]))
    differ = [k for k in common if not equal(state["old"][k], state["new"][k])]
    only = sorted(set(state["old"]) ^ set(state["new"]))
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    entry = {"time": time.strftime("%Y-%m-%dT%H:%M:%S"), **machine_info(), "old": args.old,
             "new": head.stdout.strip() + ("+changes" if _dirty() else ""), "task": args.task, "seed": args.seed,
             "pretrain_steps_each": args.pretrain, "learning_steps": args.steps,
             "tensors_compared": len(common), "tensors_differing": differ, "tensors_in_one_only": only,
             "evaluations_equal": evals["old"] == evals["new"], "evaluations": evals, "seconds": seconds}  # fmt: skip
    print(f"{len(common) - len(differ)} of {len(common)} tensors bitwise equal; evaluations "
          f"{'equal' if entry['evaluations_equal'] else 'DIFFER'} ({len(evals['new'])} of them)")  # fmt: skip
    for k in differ[:10]:
        print("differs:", k)
    append_entry(args.out, entry)
    print(f"appended to {args.out}")
    return 0 if not differ and not only and entry["evaluations_equal"] else 1


def _dirty() -> bool:
    status = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                            capture_output=True, text=True)  # fmt: skip
    return bool(status.stdout.strip())


if __name__ == "__main__":
    raise SystemExit(main())
