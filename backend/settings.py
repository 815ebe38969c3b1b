"""Deployment settings of the service, API and workers alike: environment variables only."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from backend.learner.config import RunConfig, from_dict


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
    allowed_hosts: Annotated[list[str], NoDecode] = ["127.0.0.1", "localhost"]
    """Host names the API answers to, comma-separated (a request for another ``Host`` gets 400,
    so that a page on a foreign name cannot reach the API through DNS rebinding). The default
    suits the one-machine deployment, which binds to 127.0.0.1; a server reached by a name lists
    it (``ALLOWED_HOSTS=teach.example.org,localhost``); ``*`` answers any host."""
    port: Annotated[int, Field(ge=0, le=65535)] = 8000
    """Port the API listens on (0: any free port)."""
    workers: Annotated[int, Field(ge=0)] = 1
    """Training workers that ``ailp serve`` starts beside the API (0: run them separately)."""
    admin_token: str | None = None
    """If set, the admin token created at first start is this value (else a random one)."""
    secret_key: str | None = None
    """Signs clip URLs; by default a random key kept in the artifact folder."""
    token_cache_seconds: Annotated[float, Field(ge=0, le=300)] = 5.0
    """An API process trusts a token it checked for this long: a token revoked through another
    API process is refused within this time (at once on the one that revoked it)."""
    lease_seconds: Annotated[float, Field(gt=0)] = 300.0
    """How long a teacher holds a query before it returns to the queue."""
    undo_window_seconds: Annotated[float, Field(ge=0)] = 5.0
    """The learner takes a label only once it is this old, so that a teacher can undo a slip."""
    heartbeat_seconds: Annotated[float, Field(gt=0)] = 2.0
    """How often a worker reports progress and reads pause/stop requests."""
    stale_after_seconds: Annotated[float, Field(gt=0)] = 60.0
    """A running run whose worker has not reported for this long is taken over. Heartbeats come
    from a timer thread, so only a dead or frozen worker goes this long without one."""
    checkpoint_seconds: Annotated[float, Field(gt=0)] = 300.0
    """A worker also checkpoints its run at the first episode end after this many seconds since
    its last checkpoint (besides every ``checkpoint_interval`` environment steps), so that a
    taken-over run on a slow machine, pre-training included, redoes little."""
    poll_seconds: Annotated[float, Field(gt=0)] = 1.0
    """How often an idle worker looks for a queued run."""
    clip_width: Annotated[int, Field(ge=16, le=1920)] = 320
    """Clip width in pixels (even)."""
    clip_height: Annotated[int, Field(ge=16, le=1080)] = 240
    """Clip height in pixels (even)."""
    clip_stride: Annotated[int, Field(ge=1)] = 4
    """Render every n-th simulator state (a 250-step episode gives 64 frames at 4)."""
    clip_fps: Annotated[int, Field(ge=1, le=120)] = 20
    """Playback frame rate of clips (64 frames at 20 fps: 3.2 s, Meta-World's real time)."""
    clip_quality: Literal["fast", "full"] = "fast"
    """fast: no shadows, reflections or multisampling; full: MuJoCo's defaults."""
    mujoco_gl: Literal["egl", "osmesa", "auto"] = "auto"
    """Off-screen GL backend of the renderer; auto tries EGL, then OSMesa."""
    max_upload_bytes: Annotated[int, Field(gt=0)] = 64 * 1024 * 1024
    """Largest accepted demonstration upload."""
    max_upload_array_bytes: Annotated[int, Field(gt=0)] = 64 * 1024 * 1024
    """Largest total size of an upload's arrays once decompressed, read from the zip directory
    and the .npy headers before anything is decompressed (a 250-step Meta-World episode holds
    about 0.3 MB, so the default admits some 200 of them)."""
    max_dataset_upload_bytes: Annotated[int, Field(gt=0)] = 1024 * 1024 * 1024
    """Largest accepted teaching dataset (an hf export, zipped), and the largest its files may
    add up to once unzipped (read from the zip directory before anything is unzipped)."""
    worker_threads: Annotated[int, Field(ge=0)] = 0
    """Torch threads of a training worker; 0 (default): chosen from the machine's load at every
    heartbeat, 2 while nothing else keeps a core busy and 1 beside other work
    (``backend.machine.choose_threads``, measured by ``bench/worker_threads.py``)."""
    worker_device: str = "cpu"
    """Torch device a worker trains on: cpu, cuda, cuda:1 (checked when the worker starts)."""
    public_docs: bool = False
    """Serve /openapi.json without a token (``/docs`` then works for anyone who can reach the
    API); otherwise the schema needs a token, and /docs signs its requests with the UI's."""
    frontend_dir: Path = Path(__file__).resolve().parents[1] / "frontend" / "dist"
    """The built browser UI (``npm run build``), served at /; absent: the API alone."""
    prewarm_seeds: Annotated[int, Field(ge=0, le=16)] = 2
    """Seeds per task in use that an idle worker keeps pre-trained ahead of new runs, so that a
    new run without a fixed seed starts learning at once (0: none; ``backend/warm_start.py``)."""
    train_niceness: Annotated[int, Field(ge=0, le=19)] = 0
    """Niceness added to a worker's training loop (its clip renderer keeps normal priority). 0 by
    default: the renderer is kept responsive by ``RENDER_YIELD_SHARE`` instead, so that training
    competes fairly with the rest of the machine rather than starving beside any busy process."""
    render_yield_share: Annotated[float, Field(ge=0.0, le=0.9)] = 0.5
    """While a run's pairs wait for their clips, the share of its training loop's time that the
    worker gives to its renderer (0: none)."""
    teleop_local: bool = True
    """The dashboard's "Record a demonstration" starts a tele-operation viewer on this machine
    (one-machine deployments); otherwise it shows the ``ailp teleop`` command to run."""
    teleop_idle_seconds: Annotated[float, Field(gt=0)] = 300.0
    """A viewer the service started stops after this long with no browser and no input; its
    token is revoked then."""
    teleop_token_seconds: Annotated[float, Field(gt=0)] = 4 * 3600.0
    """Lifetime of a tele-operation session's token (it works for its one run only)."""
    teleop_public_url: str | None = None
    """The API's URL as a teacher's machine reaches it, for the ``ailp teleop`` command the
    dashboard shows (default: the URL the browser used)."""

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _host_list(cls, value: Any) -> Any:
        if isinstance(value, str):
            value = [h.strip() for h in value.split(",")]
        if isinstance(value, list) and (not value or any(not isinstance(h, str) or not h for h in value)):
            raise ValueError("a comma-separated list of host names, e.g. teach.example.org,localhost, or *")
        return value


MACHINE_FIELDS = ("data_dir", "threads", "device")
"""The RunConfig fields that :func:`run_config_for_worker` takes from this machine's settings."""


def run_config_for_worker(config: dict[str, Any], settings: Settings) -> RunConfig:
    """A run's stored config as this machine's worker trains it (the API asks too, to choose a
    seed whose pre-training this machine has cached)."""
    cfg = from_dict(RunConfig, config)
    # Where caches live, how many threads train and on which device are the machine's business;
    # with WORKER_THREADS=0 the heartbeat chooses the threads as the machine's load changes.
    threads = settings.worker_threads or 1
    return replace(cfg, data_dir=str(settings.data_dir), threads=threads, device=settings.worker_device)
