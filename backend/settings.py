"""Deployment settings of the service, API and workers alike: environment variables only."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Every field is read from the environment variable of the same name, upper-cased."""

    model_config = SettingsConfigDict(env_prefix="", case_sensitive=False, extra="ignore")

    database_url: str = "sqlite:///data/ailp.db"
    """SQLAlchemy URL; e.g. postgresql+psycopg://user@host:5432/db for PostgreSQL."""
    data_dir: Path = Path("data")
    """Cache of generated demonstrations and shared pre-trainings."""
    artifact_dir: Path = Path("data/artifacts")
    """Trajectory arrays, clips and checkpoints (shared by the API and every worker)."""
    host: str = "127.0.0.1"
    """Address the API binds to."""
    port: int = Field(8000, ge=0, le=65535)
    """Port the API listens on (0: any free port)."""
    workers: int = Field(1, ge=0)
    """Training workers that ``ailp serve`` starts beside the API (0: run them separately)."""
    admin_token: str | None = None
    """If set, the admin token created at first start is this value (else a random one)."""
    secret_key: str | None = None
    """Signs clip URLs; by default a random key kept in the artifact folder."""
    lease_seconds: float = Field(300.0, gt=0)
    """How long a teacher holds a query before it returns to the queue."""
    heartbeat_seconds: float = Field(2.0, gt=0)
    """How often a worker reports progress and reads pause/stop requests."""
    stale_after_seconds: float = Field(60.0, gt=0)
    """A running run whose worker has not reported for this long is taken over."""
    poll_seconds: float = Field(1.0, gt=0)
    """How often an idle worker looks for a queued run."""
    clip_width: int = Field(320, ge=16, le=1920)
    """Clip width in pixels (even)."""
    clip_height: int = Field(240, ge=16, le=1080)
    """Clip height in pixels (even)."""
    clip_stride: int = Field(3, ge=1)
    """Render every n-th simulator state (a 250-step episode gives 85 frames at 3)."""
    clip_fps: int = Field(25, ge=1, le=120)
    """Playback frame rate of clips (85 frames at 25 fps: 3.4 s, about Meta-World's real time)."""
    clip_quality: Literal["fast", "full"] = "fast"
    """fast: no shadows, reflections or multisampling; full: MuJoCo's defaults."""
    render_ahead: int = Field(40, ge=1)
    """Queries rendered ahead of the teachers, per run."""
    mujoco_gl: Literal["egl", "osmesa", "auto"] = "auto"
    """Off-screen GL backend of the renderer; auto tries EGL, then OSMesa."""
    max_upload_bytes: int = Field(64 * 1024 * 1024, gt=0)
    """Largest accepted demonstration upload."""
    worker_threads: int = Field(2, ge=1)
    """Torch threads of a training worker."""
