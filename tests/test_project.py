"""The project's own promises: CI runs the README's test command; the learner stays pure."""

import ast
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
