"""No Docker engine runs here, so the compose file is checked against what the service reads."""

from __future__ import annotations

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
