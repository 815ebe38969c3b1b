"""A grid cell run directly (no Ray): its result, a stale log of a sitting that died before its
first checkpoint, and a raised budget extending a finished cell."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from backend.grid.cell import SITTINGS_NAME, read_result, run_cell
from backend.learner.config import Method
from tests.conftest import tiny_config


def test_a_fresh_start_drops_the_log_of_a_sitting_without_checkpoint(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, steps=400, method=Method.SAC)
    cell = tmp_path / "cell"
    cell.mkdir()
    stale = {"step": 0, "env_steps": 50, "phase": "learning", "eval/success": 0.123}
    (cell / "metrics.jsonl").write_text(json.dumps(stale) + "\n")  # no checkpoint beside it
    result = run_cell("t/sac/seed-0", "sac", cfg, cell)
    steps = [p["step"] for p in result["curve"]]
    assert steps == sorted(set(steps)) and steps[0] == 0 and steps[-1] >= 400
    assert all(p["success"] != 0.123 for p in result["curve"])
    assert read_result(cell) == result


def test_a_raised_budget_extends_the_finished_cell(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, steps=400, method=Method.SAC)
    cell = tmp_path / "cell"
    first = run_cell("t/sac/seed-0", "sac", cfg, cell)
    again = run_cell("t/sac/seed-0", "sac", cfg, cell)
    assert again == first  # done: nothing runs
    longer = run_cell("t/sac/seed-0", "sac", replace(cfg, steps=800), cell)
    assert longer["steps"] >= 800
    assert longer["curve"][: len(first["curve"])] == first["curve"]  # extended, not restarted
    sittings = json.loads((cell / SITTINGS_NAME).read_text())
    assert len(sittings) == 2 and sittings[1]["from_env_steps"] == first["env_steps"]
