"""``ailp teleop``'s errors: one line naming the flag, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from backend.cli import main
from tests.processes import free_port


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["teleop"], "--run (with --api and --token) or --task is required"),
        (["teleop", "--api", "http://127.0.0.1:9"], "--api, --token (AILP_TOKEN or --token-file) and --run go"),
        (["teleop", "--api", "http://x", "--run", "1", "--token-file", "/no/such/file"], "--token-file: "),
        (["teleop", "--task", "HalfCheetah-v5"], "--task: task 'HalfCheetah-v5' cannot be tele-operated"),
        (["teleop", "--task", "no-such-task"], "--task: unknown task 'no-such-task'"),
        (["teleop", "--task", "point-reach", "--idle-timeout", "0"], "--idle-timeout: must be > 0"),
        (["teleop", "--api", "http://127.0.0.1:{port}", "--token", "t", "--run", "1"], "--run: http://127.0.0.1:"),
    ],
)
def test_teleop_errors_name_the_flag(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("AILP_TOKEN", raising=False)
    port = free_port()  # nothing listens there
    assert main([a.format(port=port) for a in argv]) == 2
    err = capsys.readouterr().err
    assert f"ailp: error: {message}" in err and "Traceback" not in err


def test_the_token_may_come_from_the_environment_or_a_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    port = free_port()  # nothing listens there: the run is asked for with the token, and refused
    monkeypatch.setenv("AILP_TOKEN", "from-env")
    assert main(["teleop", "--api", f"http://127.0.0.1:{port}", "--run", "1"]) == 2
    assert "--run: http://127.0.0.1:" in capsys.readouterr().err  # it got past the token check
    monkeypatch.delenv("AILP_TOKEN")
    (tmp_path / "token").write_text("from-file\n")
    assert (
        main(["teleop", "--api", f"http://127.0.0.1:{port}", "--run", "1", "--token-file", str(tmp_path / "token")])
        == 2
    )
    assert "--run: http://127.0.0.1:" in capsys.readouterr().err
