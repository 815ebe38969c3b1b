"""No Docker engine runs here, so the compose file is checked against what the service reads."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import yaml

from backend.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
# Read by processes other than our settings class (the GL library, the postgres image).
EXTERNAL = {"MUJOCO_GL", "POSTGRES_USER", "POSTGRES_PASSWORD", "POSTGRES_DB"}


def _compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def test_compose_variables_are_settings_the_service_reads() -> None:
    known = {name.upper() for name in Settings.model_fields} | EXTERNAL
    services = _compose()["services"]
    assert {"db", "api", "worker"} <= set(services)
    for name, svc in services.items():
        unknown = set(svc.get("environment", {})) - known
        assert not unknown, f"{name}: {unknown} are read by nothing"
    for name in ("api", "worker"):
        env = services[name]["environment"]
        assert env["DATABASE_URL"].startswith("postgresql+psycopg://") and "@db:5432/" in env["DATABASE_URL"]
        assert env["ARTIFACT_DIR"].startswith("/data")
    assert services["api"]["environment"]["WORKERS"] == "0"  # workers are their own service
    assert services["worker"]["command"] == ["ailp", "worker"] and services["api"]["command"] == ["ailp", "serve"]


def test_settings_parse_the_compose_values() -> None:
    for name in ("api", "worker"):
        env = {k: v for k, v in _compose()["services"][name]["environment"].items() if k not in EXTERNAL}
        env = {
            k: v.replace("${POSTGRES_PASSWORD:-ailp}", "ailp")
            for k, v in env.items()
            if "${" not in v or "POSTGRES" in v
        }
        s = Settings(**{k.lower(): v for k, v in env.items()})
        assert str(s.artifact_dir).startswith("/data")


def test_api_and_workers_share_the_artifact_volume() -> None:
    c = _compose()
    mounts = {n: c["services"][n]["volumes"] for n in ("api", "worker")}
    assert mounts["api"] == mounts["worker"] == ["artifacts:/data"]
    assert "artifacts" in c["volumes"] and "pgdata" in c["volumes"]


def test_dockerfile_installs_the_cpu_torch_pin_and_the_render_libraries() -> None:
    text = (ROOT / "Dockerfile").read_text()
    assert "torch==2.13.0" in text and "libegl1" in text and "libosmesa6" in text and "ffmpeg" in text
    assert 'CMD ["ailp", "serve"]' in text


def _stages() -> list[tuple[str, list[str]]]:
    """(name, instructions) per stage of the Dockerfile, continuation lines joined; a stage
    built FROM an earlier one starts with that one's instructions."""
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    stages: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.upper().startswith("FROM "):
            parts = line.split()
            inherited = list(dict(stages).get(parts[1], []))
            stages.append((parts[3] if len(parts) > 3 and parts[2].upper() == "AS" else "final", inherited))
        else:
            stages[-1][1].append(line)
    return stages


def test_the_image_builds_the_ui_and_serves_it() -> None:
    stages = dict(_stages())
    final = stages["final"]
    env = " ".join(i for i in final if i.startswith("ENV "))
    frontend_dir = env.split("FRONTEND_DIR=")[1].split()[0]
    ui_copies = [i.split() for i in final if i.startswith("COPY --from=")]
    assert [c[1:] for c in ui_copies] == [["--from=ui", "/ui/dist", frontend_dir]], ui_copies
    ui = stages["ui"]
    runs = " && ".join(i for i in ui if i.startswith("RUN "))
    assert "npm ci" in runs and runs.index("gen:api") < runs.index("npm run build")
    assert "COPY frontend/package.json frontend/package-lock.json ./" in ui and "COPY frontend/ ./" in ui
    assert any(i.startswith("COPY --from=schema") and "openapi.json" in i for i in ui)
    assert any("scripts/openapi.py" in i for i in stages["schema"] if i.startswith("RUN "))
    # What the build context holds for it, and what it must not send (local builds, venvs).
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {"frontend/node_modules", "frontend/dist", ".venv"} <= set(ignored)
    build = json.loads((ROOT / "frontend" / "package.json").read_text())["scripts"]["build"]
    assert "vite build" in build and "copy-docs-assets" in build  # /docs offline: Swagger UI in dist


def test_the_image_installs_every_file_serve_needs(tmp_path: Path) -> None:
    final = dict(_stages())["final"]
    copied = {src for i in final if i.startswith("COPY ") and "--from" not in i for src in i.split()[1:-1]}
    packages = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    assert {"pyproject.toml", "README.md"} | {p.rstrip("*") for p in packages["include"]} <= copied
    assert "RUN pip install --no-cache-dir ." in final
    # `pip install .` (not editable, as in the image) must carry the migrations and data files.
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    (wheel,) = tmp_path.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    migrations = {f"storage/migrations/versions/{p.name}" for p in (ROOT / "storage/migrations/versions").glob("*.py")}
    needed = {"storage/migrations/env.py", "storage/migrations/script.py.mako", "backend/demos/stats.json"}
    assert needed | migrations <= names, sorted((needed | migrations) - names)
