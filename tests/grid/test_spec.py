"""Grid files: the cells of the cartesian product, excludes, budgets, and clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from backend.grid.spec import load_grid, parse_grid
from backend.learner.config import ConfigError, Method

BASE = """
name = "t"
steps = 3000
[steps_per_task]
drawer-close-v3 = 1000
[axes]
task = ["button-press", "drawer-close"]
method = ["ailp", "pebble", "airl", "sac"]
demos = [0, 1]
alpha = [0.5, 1.0]
seed = [0, 1]
[[exclude]]
method = "airl"
demos = 0
[report]
reference = "ailp demos=1 alpha=1.0"
"""


def test_product_excludes_and_canonical_cells() -> None:
    g = parse_grid(BASE)
    ids = [c.id for c in g.cells]
    assert len(ids) == len(set(ids))
    # ailp: 2 demos x 2 alpha; pebble and sac read neither demos nor alpha, airl reads demos
    # (1 only) but not alpha (it asks no preferences): 4 + 1 + 1 + 1 variants.
    assert g.variants == (
        "ailp demos=0 alpha=0.5",
        "ailp demos=0 alpha=1.0",
        "ailp demos=1 alpha=0.5",
        "ailp demos=1 alpha=1.0",
        "pebble",
        "airl demos=1",
        "sac",
    )
    assert len(g.cells) == 7 * 2 * 2
    pebble = [c for c in g.cells if c.config.method is Method.PEBBLE]
    assert {c.config.demos for c in pebble} == {0}  # no demonstrations for a method that reads none
    assert {c.config.steps for c in g.cells if c.config.task == "drawer-close"} == {1000}
    assert {c.config.steps for c in g.cells if c.config.task == "button-press"} == {3000}
    assert g.cells[0].id == "button-press/ailp_demos=0_alpha=0.5/seed-0"


def test_ids_do_not_depend_on_the_budget() -> None:
    a = parse_grid(BASE)
    b = parse_grid(BASE.replace("steps = 3000", "steps = 9000"))
    assert [c.id for c in a.cells] == [c.id for c in b.cells]
    assert {c.config.steps for c in b.cells if c.config.task == "button-press"} == {9000}


def test_config_table_applies_to_every_cell() -> None:
    g = parse_grid(BASE.replace("[axes]", "[config]\neval = { interval = 500, episodes = 3 }\n[axes]"))
    assert {(c.config.eval.interval, c.config.eval.episodes) for c in g.cells} == {(500, 3)}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("steps = 3000", "steps = 0"), "steps:"),
        (('name = "t"', ""), "name:"),
        (("alpha = [0.5, 1.0]", "alfa = [0.5]"), "axes.alfa: not a config field"),
        (("alpha = [0.5, 1.0]", "threads = [1, 2]"), "axes.threads: not an axis"),
        (("alpha = [0.5, 1.0]", "alpha = [-1.0]"), "ldre.alpha"),
        (('method = ["ailp"', 'method = ["nope"'), "is not one of"),
        (("drawer-close-v3 = 1000", "door-open = 1000"), "steps_per_task.door-open: not a task of this grid"),
        (('reference = "ailp demos=1 alpha=1.0"', 'reference = "ailp"'), "report.reference"),
        (('name = "t"', 'oops = 1\nname = "t"'), "oops: not a grid key"),
        (("demos = 0\n[report]", "demos = 0\nalfa = 1\n[report]"), "exclude[0].alfa: not a config field"),
    ],
)
def test_errors_name_the_key(edit: tuple[str, str], message: str) -> None:
    text = BASE.replace(*edit)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace(".", r"\.")):
        parse_grid(text)


def test_a_cell_that_no_run_could_have_is_refused() -> None:
    text = BASE.replace('method = ["ailp", "pebble", "airl", "sac"]', 'method = ["bc-pebble"]')
    with pytest.raises(ConfigError, match=r"cell .*method=bc-pebble.*demos=0.*clones the demonstrations"):
        parse_grid(text)


def test_cells_selects_by_id_pattern_and_refuses_a_pattern_that_matches_nothing() -> None:
    g = parse_grid(BASE)
    sac = g.select(["*/sac/*"])
    assert [c.id for c in sac] == [c.id for c in g.cells if c.config.method is Method.SAC] and len(sac) == 4
    # Several patterns: the union, in the grid's order, each cell once.
    both = g.select(["drawer-close/sac/seed-1", "*/sac/seed-1"])
    assert [c.id for c in both] == ["button-press/sac/seed-1", "drawer-close/sac/seed-1"]
    with pytest.raises(ConfigError, match=r"--cells: 'button-press/sack/\*' matches no cell of grid t"):
        g.select(["*/sac/*", "button-press/sack/*"])


def test_shipped_grids_parse() -> None:
    files = sorted(Path("bench/grids").glob("*.toml"))
    assert {f.stem for f in files} >= {"fig2", "fig2-reduced", "fig3", "fig3-reduced", "fig5", "fig5-reduced"}
    for f in files:
        g = load_grid(f)
        assert g.cells and g.description.strip(), f
        assert g.reference is not None, f


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["grid", "run", "{tmp}/none.toml"], "ailp: error: GRID: no such file {tmp}/none.toml"),
        (
            ["grid", "run", "{tmp}/bad.toml", "--dry-run"],
            "ailp: error: GRID: {tmp}/bad.toml: axes.alfa: not a config field",
        ),
        (["grid", "report", "{tmp}"], "ailp: error: DIR: {tmp} is not a grid's results folder"),
        (["grid", "run", "{tmp}/bad.toml", "--cpus-per-cell", "0"], "--cpus-per-cell: '0' must be > 0"),
        (
            ["grid", "run", "{tmp}/good.toml", "--dry-run", "--cells", "*/sack/*"],
            "ailp: error: --cells: '*/sack/*' matches no cell of grid t",
        ),
    ],
)
def test_cli_errors_name_the_file_key_or_flag(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from backend.cli import main

    (tmp_path / "bad.toml").write_text(BASE.replace("alpha = [0.5, 1.0]", "alfa = [0.5]"))
    (tmp_path / "good.toml").write_text(BASE)
    try:
        code = main([a.format(tmp=tmp_path) for a in argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code  # type: ignore[assignment]
    assert code == 2
    err = capsys.readouterr().err
    assert message.format(tmp=tmp_path) in err
    assert "Traceback" not in err


def test_dry_run_marks_the_cells_left_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from backend.cli import main

    (tmp_path / "t.toml").write_text(BASE)
    argv = ["grid", "run", str(tmp_path / "t.toml"), "--results", str(tmp_path / "r"), "--dry-run"]
    assert main([*argv, "--cells", "button-press/sac/*"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "new      button-press/sac/seed-0  (3000 steps)" in lines
    assert "skipped  drawer-close/sac/seed-0  (1000 steps)" in lines
    assert sum(line.startswith("new ") for line in lines) == 2
    assert len(lines) == len(parse_grid(BASE).cells)
