"""A tiny grid through a real local Ray and the real CLI: it runs, survives its driver and its
Ray being killed (the re-run resumes each cell and gives the uninterrupted results), and reports."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest

from backend.grid.cell import CHECKPOINT_NAME, RESULT_NAME, SITTINGS_NAME
from tests.processes import wait_until

GRID = """
name = "tiny"
description = "point-reach, AILP and SAC, 2 seeds: the grid test."
steps = 1200

[config]
checkpoint_interval = 120
sac = { hidden_sizes = [64, 64], batch_size = 64 }
ldre = { hidden_sizes = [32, 32], batch_size = 64, update_interval = 10 }
feedback = { prefs_per_round = 4, query_interval = 200 }
pretrain = { random_steps = 200, entropy_steps = 200 }
eval = { interval = 400, episodes = 5 }

[axes]
method = ["ailp", "sac"]
task = ["point-reach"]
seed = [0, 1]

[report]
reference = "ailp"
"""
CELLS = ["point-reach/ailp/seed-0", "point-reach/ailp/seed-1", "point-reach/sac/seed-0", "point-reach/sac/seed-1"]


def _grid(tmp: Path) -> Path:
    path = tmp / "tiny.toml"
    path.write_text(GRID)
    return path


def _cmd(grid: Path, results: Path) -> list[str]:
    return [sys.executable, "-m", "backend.cli", "grid", "run", str(grid), "--results", str(results),
            "--progress-interval", "2"]  # fmt: skip


def _env(tmp: Path) -> dict[str, str]:
    # Its own Ray session folder, so the test never meets a Ray that another program started;
    # short, because Ray's socket paths must fit in 107 bytes.
    return {**os.environ, "RAY_TMPDIR": tempfile.mkdtemp(prefix="ray", dir="/tmp"), "MUJOCO_GL": "egl"}


def _curves(results: Path) -> dict[str, list[dict[str, object]]]:
    return {c: json.loads((results / "cells" / c / RESULT_NAME).read_text())["curve"] for c in CELLS}


def _unlocked(cell: Path) -> bool:
    """No process holds the cell (every Ray worker of a killed driver has ended)."""
    lock = cell / ".lock"
    if not lock.exists():
        return True
    with lock.open("w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        fcntl.flock(f, fcntl.LOCK_UN)
        return True


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("grid-a")
    results = tmp / "results"
    proc = subprocess.run(_cmd(_grid(tmp), results), env=_env(tmp), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "grid tiny: 4 cells, 0 done, 4 to run" in proc.stderr
    assert "grid tiny: 4/4 done, 0 failed" in proc.stderr
    return results


def test_uninterrupted_grid_finishes_every_cell(uninterrupted: Path) -> None:
    for c in CELLS:
        result = json.loads((uninterrupted / "cells" / c / RESULT_NAME).read_text())
        assert result["steps"] >= 1200 and result["id"] == c
        assert result["curve"][0]["step"] == 0 and result["curve"][-1]["step"] >= 1200
        assert result["sittings"][0]["threads"] == 1 and result["sittings"][0]["cpu_flags"] is not None
    # One shared pre-training per seed (AILP's cells), not one per cell.
    assert len(list((uninterrupted / "data" / "pretrain").glob("*.pt"))) == 2
    # SAC on the true reward learns point-reach within the budget (a random policy's return is
    # about -44, its success 5 %): the grid runs real learners.
    sac = [json.loads((uninterrupted / "cells" / c / RESULT_NAME).read_text()) for c in CELLS if "sac" in c]
    assert all(r["curve"][-1]["return"] > -25 for r in sac), [r["curve"][-1] for r in sac]
    assert max(r["curve"][-1]["success"] for r in sac) >= 0.3


def _session_pids(env: dict[str, str]) -> list[int]:
    """Every process of the Ray session started with ``env`` (raylet, GCS, workers), found by
    the session folder they all inherit."""
    mark = f"RAY_TMPDIR={env['RAY_TMPDIR']}".encode()
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and mark in (proc / "environ").read_bytes().split(b"\0"):
                pids.append(int(proc.name))
        except OSError:  # ended meanwhile, or not ours to read
            continue
    return pids


def test_killed_driver_resumes_each_cell_to_the_same_results(uninterrupted: Path, tmp_path: Path) -> None:
    grid, results, env = _grid(tmp_path), tmp_path / "results", _env(tmp_path)
    driver = subprocess.Popen(_cmd(grid, results), env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)  # fmt: skip

    def mid_learning() -> bool:
        # A cell has checkpointed past its pre-training (400 steps) and is not finished.
        for c in CELLS:
            d = results / "cells" / c
            try:
                sittings = json.loads((d / SITTINGS_NAME).read_text())
            except (OSError, ValueError):
                continue
            if not (d / RESULT_NAME).exists() and sittings and sittings[-1]["to_env_steps"] >= 700:
                return True
        return False

    try:
        wait_until(mid_learning, 300, "a cell checkpointed mid-learning", every=0.05)
    finally:
        # The driver and its whole Ray session at once, as when the machine dies: Ray alone
        # ends a dead driver's workers only after a while, in which a fast machine finished
        # the cell that was mid-learning and left nothing to resume.
        session = [p for p in _session_pids(env) if p != driver.pid]
        for pid in [driver.pid, *session]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        driver.wait(30)
    assert session, "no process of the grid's Ray session was found to kill"
    wait_until(lambda: all(_unlocked(results / "cells" / c) for c in CELLS), 60, "the killed driver's cells to end")
    unfinished = [c for c in CELLS if not (results / "cells" / c / RESULT_NAME).exists()]
    assert unfinished, "the driver was killed after every cell had finished"

    # The report of a half-filled grid says plainly what is missing.
    rep = subprocess.run([sys.executable, "-m", "backend.cli", "grid", "report", str(results), "--reps", "200"],
                         env=_env(tmp_path), capture_output=True, text=True, timeout=300)  # fmt: skip
    assert rep.returncode == 0, rep.stderr[-3000:]
    md = (results / "report" / "report.md").read_text()
    assert f"{len(unfinished)} of 4 cells are missing" in md
    assert any(f"`{c}`" in md for c in unfinished)

    again = subprocess.run(_cmd(grid, results), env=_env(tmp_path), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"{4 - len(unfinished)} done, {len(unfinished)} to run" in again.stderr
    resumed = [
        c
        for c in unfinished
        if len(json.loads((results / "cells" / c / SITTINGS_NAME).read_text())) == 2
        and json.loads((results / "cells" / c / SITTINGS_NAME).read_text())[1]["from_env_steps"] > 0
    ]
    assert resumed, "no cell resumed from a checkpoint"
    assert (results / "cells" / resumed[0] / CHECKPOINT_NAME).is_file()
    # Bit-identical: checkpoints are taken between episodes and hold every generator's state.
    assert _curves(results) == _curves(uninterrupted)


def test_cells_runs_only_the_cells_it_names(uninterrupted: Path, tmp_path: Path) -> None:
    results = tmp_path / "results"
    shutil.copytree(uninterrupted, results)
    for c in ("point-reach/sac/seed-1", "point-reach/ailp/seed-0"):
        shutil.rmtree(results / "cells" / c)
    proc = subprocess.run([*_cmd(_grid(tmp_path), results), "--cells", "point-reach/sac/*"],
                          env=_env(tmp_path), capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "grid tiny: 4 cells, 2 done, 1 to run (1 unfinished left out of this sitting)" in proc.stderr
    assert not (results / "cells" / "point-reach/ailp/seed-0").exists()
    rerun = json.loads((results / "cells" / "point-reach/sac/seed-1" / RESULT_NAME).read_text())["curve"]
    assert rerun == _curves(uninterrupted)["point-reach/sac/seed-1"]
    # The record still describes the whole grid, so its report says what is missing.
    assert len(json.loads((results / "grid.json").read_text())["cells"]) == 4


def _report(results: Path, out: Path) -> dict[str, Any]:
    """``ailp grid report RESULTS --out OUT``; returns the summary it wrote."""
    proc = subprocess.run([sys.executable, "-m", "backend.cli", "grid", "report", str(results), "--out", str(out),
                           "--reps", "500"], capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def test_report_has_iqm_with_cis_figures_and_improvement(uninterrupted: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    summary = _report(uninterrupted, out)
    md = (out / "report.md").read_text()
    assert "All 4 cells are done." in md
    row = next(line for line in md.splitlines() if line.startswith("| SAC (true reward) | 2/2 | 1/1 |"))
    low, high = (float(v) for v in row.split("[")[1].split("]")[0].split(", "))
    value = float(row.split(" | ")[3].split(" [")[0])
    assert 0 <= low <= value <= high <= 1
    assert "| SAC (true reward) | 1 |" in md  # P(AILP > SAC) over the one task
    assert set(summary["final"]) == {"ailp", "sac"}
    assert summary["improvement"]["sac"]["success"][1] <= summary["improvement"]["sac"]["success"][2]
    # The headline is the area under each curve; the final score, reach, collapse and start beside it.
    assert md.index("## Area under the curve") < md.index("## Final performance")
    for variant in ("ailp", "sac"):
        assert 0 <= summary["area"][variant]["success"][0] <= 1
        reach = summary["reach"][variant]["point-reach"]
        assert len(reach["first"]) == 2 and reach["collapsed"] <= reach["reached"] <= 2
    assert set(summary["start"]) == {"point-reach"} and 0 <= summary["start"]["point-reach"]["mean"] <= 1
    assert "P(X > Y), area under the curve, success rate" in md
    for png in ("all_variants.png", "all_variants_profile.png", "per_task.png", "improvement.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, png
    # The report folder is self-contained: it rebuilds from its own copy of the results.
    assert (out / "cells" / CELLS[0] / RESULT_NAME).is_file()
    assert _report(out, out) == summary
    # A variant's intervals do not move when another variant's cells come or go (a grid filled
    # over several sittings reports its finished variants the same each time).
    for cell in CELLS[:2]:
        (out / "cells" / cell / RESULT_NAME).unlink()
    partial = _report(out, out)
    assert partial["done"] == 2 and "success" not in partial["final"]["ailp"]
    assert partial["final"]["sac"] == summary["final"]["sac"]
