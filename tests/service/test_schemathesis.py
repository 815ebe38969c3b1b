"""Schemathesis against the real service (``ailp serve``), every check on (``schemathesis.toml``):
no server errors, no response that the schema does not declare, no schema-valid request refused
or schema-invalid one accepted. Bounded in time here; run it longer by hand (see the toml)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

from tests.processes import free_port, wait_healthy

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "ailp_schemathesis-admin"
MAX_SECONDS = int(os.environ.get("AILP_SCHEMATHESIS_SECONDS", "75"))


def test_schemathesis_finds_nothing(database_url: str, tmp_path: Path) -> None:
    port = free_port()
    env = {**os.environ, "DATABASE_URL": database_url, "ARTIFACT_DIR": str(tmp_path / "art"),
           "DATA_DIR": str(tmp_path / "data"), "ADMIN_TOKEN": TOKEN, "PORT": str(port), "WORKERS": "0",
           "PUBLIC_DOCS": "1", "AILP_TOKEN": TOKEN,
           # The API's contract, not a viewer process per generated run (tests/service/test_teleop_api.py).
           "TELEOP_LOCAL": "0"}  # fmt: skip
    log = (tmp_path / "serve.log").open("wb")
    serve = subprocess.Popen([sys.executable, "-m", "backend.cli", "serve"], env=env, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    try:
        wait_healthy(f"http://127.0.0.1:{port}")
        st = Path(sys.executable).with_name("schemathesis")
        run = subprocess.run(
            [str(st), "run", f"http://127.0.0.1:{port}/openapi.json", "--max-time", str(MAX_SECONDS),
             # One worker: with two, hypothesis parses lambdas in two threads at once, and
             # CPython 3.11's AST state is shared between threads, so ast.parse can fail with
             # "SystemError: AST constructor recursion depth mismatch" (cpython gh-106905).
             "--workers", "1", "--no-color"],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=MAX_SECONDS + 240,
        )  # fmt: skip
    finally:
        os.killpg(serve.pid, signal.SIGTERM)
        serve.wait(60)
        log.close()
    out = run.stdout + run.stderr
    tested = re.search(r"Tested:\s+(\d+)", out)
    cases = re.search(r"(\d+) generated", out)
    figures = {
        "database": database_url.split(":")[0].split("+")[0],
        "operations": int(tested.group(1)) if tested else None,
        "test_cases": int(cases.group(1)) if cases else None,
        "failures": 0 if run.returncode == 0 else out.count("Test Case ID"),
        "seconds": MAX_SECONDS,
    }
    results = ROOT / "test-output" / "schemathesis"
    results.mkdir(parents=True, exist_ok=True)
    (results / f"{figures['database']}.json").write_text(json.dumps(figures, indent=2) + "\n")
    (results / f"{figures['database']}.txt").write_text(out)
    assert "Configuration:" in out and "schemathesis.toml" in out, out[-2000:]  # our checks, not defaults
    assert run.returncode == 0, out[-6000:]
    assert figures["operations"] and figures["operations"] >= 25 and (figures["test_cases"] or 0) > 200, figures
