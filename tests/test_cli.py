"""The CLI: clear one-line errors, and a train -> eval round trip."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

AILP = [sys.executable, "-m", "backend.cli"]


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*AILP, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env={"PYTHONPATH": str(Path(__file__).parents[1]), "PATH": "/usr/bin:/bin"},
    )


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--task", "nope"], "--task"),
        (["--steps", "-5"], "--steps"),
        (["--steps", "ten"], "--steps"),
        (["--alpha", "-1"], "--alpha"),
        (["--pref-loss", "cubic"], "--pref-loss"),
        (["--demo-kind", "great"], "--demo-kind"),
        (["--teacher", "psychic"], "--teacher"),
        (["--demo-file", "missing.npz"], "--demo-file"),
        (["--config", "missing.toml"], "--config"),
        (["--task", "Pendulum-v1", "--demos", "1"], "--demos"),
        (["--device", "tpu"], "--device"),
        (["--precision", "fp8"], "--precision"),
        (["--threads", "0"], "--threads"),
    ],
)
def test_bad_input_gives_one_line_naming_the_option(tmp_path: Path, args: list[str], flag: str) -> None:
    res = _run(["train", "--quiet", "--out", str(tmp_path / "run"), *args], tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("ailp: error:") and flag in lines[0]
    assert "Traceback" not in res.stderr


def test_bad_config_file_names_the_field(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sac]\nbatch_size = 'big'\n")
    res = _run(["train", "--quiet", "--config", str(cfg)], tmp_path)
    assert res.returncode == 2 and "sac.batch_size" in res.stderr and "Traceback" not in res.stderr
    cfg.write_text("[sac]\nbatchsize = 3\n")
    res = _run(["train", "--quiet", "--config", str(cfg)], tmp_path)
    assert res.returncode == 2 and "sac.batchsize" in res.stderr


def test_precision_and_threads_flags_reach_the_run_config() -> None:
    from backend.cli import _run_config, build_parser
    from backend.learner.config import Precision

    args = build_parser().parse_args(["train", "--precision", "float32", "--threads", "1"])
    cfg = _run_config(args)
    assert cfg.sac.precision is Precision.FLOAT32 and cfg.threads == 1
    assert _run_config(build_parser().parse_args(["train"])).sac.precision is Precision.AUTO


TINY = """
demos = 1
checkpoint_interval = 200
threads = 1
[sac]
hidden_sizes = [32, 32]
batch_size = 32
buffer_capacity = 20000
[ldre]
hidden_sizes = [16, 16]
update_interval = 10
[feedback]
prefs_per_round = 4
query_interval = 120
[pretrain]
random_steps = 80
entropy_steps = 80
[eval]
interval = 200
episodes = 2
"""


def test_train_then_eval_then_resume(tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    run = tmp_path / "run"
    res = _run(
        ["train", "--task", "point-reach", "--steps", "200", "--config", str(cfg), "--out", str(run)],
        tmp_path,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["step"] >= 200 and "eval/success" in summary
    assert (run / "checkpoint.pt").is_file() and (run / "metrics.jsonl").is_file()
    res = _run(["eval", str(run), "--episodes", "3"], tmp_path)
    assert res.returncode == 0, res.stderr
    ev = json.loads(res.stdout)
    assert 0.0 <= ev["eval/success"] <= 1.0
    # The policy alone, exported, evaluates as the run folder does (the same actions).
    res = _run(["export", str(run), "--format", "policy", "--out", str(tmp_path / "policy.pt")], tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["env_id"] == "point-reach" and (tmp_path / "policy.pt").is_file()
    res = _run(["eval", "--policy", str(tmp_path / "policy.pt"), "--episodes", "3"], tmp_path)
    assert res.returncode == 0, res.stderr
    alone = json.loads(res.stdout)
    assert alone["task"] == "point-reach" and alone["eval/success"] == ev["eval/success"]
    assert alone["eval/return"] == pytest.approx(ev["eval/return"], rel=1e-4)
    res = _run(["eval", "--policy", str(tmp_path / "policy.pt"), "--task", "button-press"], tmp_path)
    assert res.returncode == 2 and "--task" in res.stderr and "observations" in res.stderr
    res = _run(["eval", "--policy", str(cfg)], tmp_path)
    assert res.returncode == 2 and "--policy" in res.stderr
    # Training into an existing run folder needs --resume.
    res = _run(["train", "--task", "point-reach", "--config", str(cfg), "--out", str(run)], tmp_path)
    assert res.returncode == 2 and "--resume" in res.stderr
    res = _run(["train", "--resume", "--out", str(run), "--steps", "400", "--quiet"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["step"] >= 400


def test_eval_of_a_non_run_folder_is_an_error(tmp_path: Path) -> None:
    res = _run(["eval", str(tmp_path)], tmp_path)
    assert res.returncode == 2 and "RUN_DIR" in res.stderr
    res = _run(["export", str(tmp_path), "--out", str(tmp_path / "p.pt")], tmp_path)
    assert res.returncode == 2 and "RUN_DIR" in res.stderr and not (tmp_path / "p.pt").exists()


def test_demos_command_writes_a_loadable_file(tmp_path: Path) -> None:
    out = tmp_path / "d.npz"
    res = _run(["demos", "--task", "point-reach", "-n", "2", "--out", str(out)], tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["n"] == 2 and out.is_file()
    res = _run(["demos", "--task", "Pendulum-v1", "-n", "2", "--out", str(out)], tmp_path)
    assert res.returncode == 2 and "--task" in res.stderr


def test_default_run_folder_is_never_reused(tmp_path: Path) -> None:
    from backend.cli import _fresh_run_dir

    base = tmp_path / "runs" / "point-reach-ailp-s0"
    assert _fresh_run_dir(base) == base
    base.mkdir(parents=True)
    assert _fresh_run_dir(base) == base.with_name("point-reach-ailp-s0-2")
    base.with_name("point-reach-ailp-s0-2").mkdir()
    assert _fresh_run_dir(base) == base.with_name("point-reach-ailp-s0-3")
