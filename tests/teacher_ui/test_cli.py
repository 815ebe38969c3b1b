"""``ailp teleop``'s errors: one line naming the flag, never a traceback."""

from __future__ import annotations

import pytest

from backend.cli import main
from tests.processes import free_port


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["teleop"], "--run (with --api and --token) or --task is required"),
        (["teleop", "--api", "http://127.0.0.1:9"], "--api, --token and --run go together"),
        (["teleop", "--task", "HalfCheetah-v5"], "--task: task 'HalfCheetah-v5' cannot be tele-operated"),
        (["teleop", "--task", "no-such-task"], "--task: unknown task 'no-such-task'"),
        (["teleop", "--task", "point-reach", "--idle-timeout", "0"], "--idle-timeout: must be > 0"),
        (["teleop", "--api", "http://127.0.0.1:{port}", "--token", "t", "--run", "1"], "--run: http://127.0.0.1:"),
    ],
)
def test_teleop_errors_name_the_flag(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    port = free_port()  # nothing listens there
    assert main([a.format(port=port) for a in argv]) == 2
    err = capsys.readouterr().err
    assert f"ailp: error: {message}" in err and "Traceback" not in err
