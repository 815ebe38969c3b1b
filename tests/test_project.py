"""The project's own promises: CI runs the README's test command; the learner stays pure; the
teaching service runs without the grid's packages."""

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_ci_runs_the_readme_test_command() -> None:
    ci = [
        line.strip()
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line.strip() and not line.startswith(("#", "set ", "cd "))
    ]
    readme = (ROOT / "README.md").read_text()
    assert ci == ["make test"]
    assert "    make test\n" in readme and "    make run\n" in readme


def test_learner_imports_no_web_database_or_rendering_code() -> None:
    forbidden = {"fastapi", "sqlalchemy", "starlette", "uvicorn", "storage", "teacher_ui", "av", "imageio"}
    for path in (ROOT / "backend" / "learner").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                assert top not in forbidden, f"{path.name} imports {name}"
                assert not name.startswith(("backend.teachers", "backend.demos", "backend.compose")), (
                    f"{path.name} imports {name}: the learner must not depend on its callers"
                )


# Run in a fresh interpreter in which the grid's packages cannot be imported, as where only the
# runtime is installed: the service, its workers and the teleop viewer start, and `ailp grid`
# says what to install instead of failing with a traceback.
WITHOUT_GRID_EXTRA = """
import importlib.abc, sys, tempfile
class Absent(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("ray", "matplotlib"):
            raise ModuleNotFoundError(f"No module named {name!r}")
sys.meta_path.insert(0, Absent())
from fastapi.testclient import TestClient
import backend.worker.worker, teacher_ui.app
from backend.cli import main
from backend.service.app import create_app
from backend.settings import Settings
with tempfile.TemporaryDirectory() as d:
    app = create_app(Settings(database_url=f"sqlite:///{d}/db.sqlite", artifact_dir=f"{d}/art", data_dir=d))
    with TestClient(app, base_url="http://127.0.0.1") as client:
        assert client.get("/api/health").status_code == 200
    print("grid exit", main(["grid", "report", d]))
print("loaded", sorted({m.split(".")[0] for m in sys.modules} & {"ray", "matplotlib"}))
"""


def test_the_service_runs_without_the_grid_extra() -> None:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {d.split("=")[0].split(">")[0].split("[")[0] for d in deps["dependencies"]}
    assert not runtime & {"ray", "matplotlib"}
    assert {"ray", "matplotlib"} <= {d.split("=")[0].split(">")[0] for d in deps["optional-dependencies"]["grid"]}
    proc = subprocess.run(
        [sys.executable, "-c", WITHOUT_GRID_EXTRA], capture_output=True, text=True, timeout=300, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "grid exit 2" in proc.stdout and "loaded []" in proc.stdout
    assert "ray and matplotlib not installed" in proc.stderr and "scripts/setup.sh grid" in proc.stderr
