"""The composition root: builds a :class:`Trainer` from a :class:`RunConfig`.

The CLI and (later) the training worker of the web service are two callers of this module;
they differ only in the feedback source they plug in.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from backend.demos import DemoError, expert_mean_return, generate_demos
from backend.envs import TASKS_WITH_EXPERT, make_env, validate_task
from backend.learner.algorithms import ALGORITHMS, method_info, shares_pretraining
from backend.learner.checkpoint import load_checkpoint, save_checkpoint
from backend.learner.config import (
    ConfigError,
    QuerySelection,
    RunConfig,
    from_dict,
    to_dict,
    validate,
)
from backend.learner.feedback import FeedbackSource
from backend.learner.imported import ImportedFeedback
from backend.learner.memory import keep_freed_memory
from backend.learner.metrics import MetricsLog, MetricsSink
from backend.learner.query import DisagreementSelector, EntropySelector, QuerySelector, UniformSelector
from backend.learner.trainer import PretrainCache, Trainer
from backend.learner.trajectory import Trajectory, load_trajectories, save_trajectories
from backend.teachers import TEACHER_PRESETS, make_teacher
from backend.teaching_data.records import TeachingData

SELECTORS: dict[QuerySelection, type[QuerySelector]] = {
    QuerySelection.ENTROPY: EntropySelector,
    QuerySelection.UNIFORM: UniformSelector,
    QuerySelection.DISAGREEMENT: DisagreementSelector,
}

CONFIG_NAME = "config.json"
METRICS_NAME = "metrics.jsonl"


def check_config(cfg: RunConfig) -> RunConfig:
    """Validate and canonicalise; raises ConfigError naming the bad field."""
    validate(cfg)
    try:
        task = validate_task(cfg.task)
    except ValueError as exc:
        raise ConfigError(f"task: {exc}") from None
    info = method_info(cfg.method)
    if cfg.demos > 0 and info.uses_demonstrations and cfg.demo_file is None and task not in TASKS_WITH_EXPERT:
        raise ConfigError(f"demos: {task} has no scripted expert; start with demos 0 and upload demonstrations")
    if info.behaviour_cloning and cfg.demos == 0:
        raise ConfigError(f"demos: {cfg.method.value} clones the demonstrations before its first step; give at least 1")
    if cfg.feedback.selection is QuerySelection.DISAGREEMENT and not (
        info.reward_ensemble and cfg.pebble.ensemble_size >= 2
    ):
        raise ConfigError("feedback.selection: disagreement needs a reward ensemble of 2 or more (the pebble methods)")
    if cfg.teacher not in TEACHER_PRESETS:
        raise ConfigError(f"teacher: unknown {cfg.teacher!r}; known: {', '.join(TEACHER_PRESETS)}")
    check_device(cfg.device)
    if cfg.demo_file is not None and not Path(cfg.demo_file).is_file():
        raise ConfigError(f"demo-file: no such file {cfg.demo_file}")
    return replace(cfg, task=task)


SERVICE_DATASET = "run:"
"""``init_from`` of a service run: ``run:ID``, another run of the same service (its worker reads it)."""
SERVICE_UPLOAD = "dataset:"
"""``init_from`` of a service run: ``dataset:ID``, an hf export uploaded to the service."""


def check_init_from(init_from: str | None, task: str) -> None:
    """A new run's dataset folder is an export whose card names this task (its tables are checked
    whole when the run starts; a resumed run never reads it again); the service checks its own."""
    from backend.teaching_data.hf import DatasetError, read_card

    if init_from is None or init_from.startswith((SERVICE_DATASET, SERVICE_UPLOAD)):
        return
    try:
        card = read_card(Path(init_from))
    except DatasetError as exc:
        raise ConfigError(f"init-from: {exc}") from None
    if card["task"] != task:
        raise ConfigError(f"init-from: the dataset teaches {card['task']}, this run's task is {task}")


def dataset_loader(
    cfg: RunConfig, obs_dim: int, act_dim: int, reader: Callable[[str], TeachingData] | None = None
) -> Callable[[], ImportedFeedback]:
    """What the trainer calls, once, to take ``cfg.init_from``: the whole dataset read and checked
    (an hf folder, or through ``reader``: the service's runs), or a ConfigError naming the problem."""
    from backend.teaching_data.hf import DatasetError, read_hf
    from backend.teaching_data.importing import imported_feedback

    ref = cfg.init_from
    assert ref is not None

    def load() -> ImportedFeedback:
        try:
            data = reader(ref) if reader is not None else read_hf(Path(ref))
            return imported_feedback(data, cfg.task, obs_dim, act_dim)
        except DatasetError as exc:
            raise ConfigError(f"init-from: {exc}") from None

    return load


def check_device(device: str) -> None:
    import torch

    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ConfigError(f"device: {device!r} is not a torch device (e.g. cpu, cuda, cuda:1)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device: {device!r} requested but CUDA is not available on this machine")
    if dev.type not in ("cpu", "cuda"):
        raise ConfigError(f"device: {device!r} is not supported (cpu or cuda)")


def _demo_cache_path(cfg: RunConfig) -> Path:
    return Path(cfg.data_dir) / "demos" / f"{cfg.task}-{cfg.demo_kind.value}-n{cfg.demos}-s{cfg.seed}.npz"


def load_demos(cfg: RunConfig) -> tuple[list[Trajectory], float | None]:
    """The run's initial demonstrations and, if the file says, the expert mean return."""
    if cfg.demos == 0 or not method_info(cfg.method).uses_demonstrations:
        return [], None
    if cfg.demo_file is not None:
        try:
            demos, meta = load_trajectories(Path(cfg.demo_file))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"demo-file: {exc}") from None
        if len(demos) < cfg.demos:
            raise ConfigError(f"demos: {cfg.demo_file} holds {len(demos)} demonstrations, {cfg.demos} requested")
        ret = meta.get("expert_mean_return")
        return demos[: cfg.demos], float(ret) if ret is not None else None
    path = _demo_cache_path(cfg)
    if path.is_file():
        return load_trajectories(path)[0], None
    try:
        # An own seed stream, so demonstrations never share random numbers with training.
        demos = generate_demos(cfg.task, cfg.demo_kind, cfg.demos, seed=10_000 + cfg.seed)
    except DemoError as exc:
        raise ConfigError(f"demos: {exc}") from None
    save_trajectories(path, demos, {"task": cfg.task, "kind": cfg.demo_kind.value})
    return demos, None


def pretrain_cache_path(cfg: RunConfig) -> Path:
    import torch

    from backend.learner.precision import compute_dtype, dtype_name

    # "auto" is keyed by what it resolves to here: machines without native bfloat16 pre-train
    # in float32 and must not share a cache with those that pre-train in bfloat16.
    dtype = compute_dtype(cfg.sac.precision, torch.device(cfg.device))
    key = json.dumps(
        {
            "task": cfg.task,
            "seed": cfg.seed,
            "pretrain": {**to_dict(cfg.pretrain), "cache": None},
            "sac": {**to_dict(cfg.sac), "precision": dtype_name(dtype)},
            "device": cfg.device,
            "v": 1,
        },
        sort_keys=True,
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return Path(cfg.data_dir) / "pretrain" / f"{cfg.task}-s{cfg.seed}-{digest}.pt"


def build_trainer(
    cfg: RunConfig,
    run_dir: Path | None,
    feedback: FeedbackSource | None = None,
    selector: QuerySelector | None = None,
    metrics_sink: MetricsSink | None = None,
    on_checkpoint: Callable[[Trainer, Path], None] | None = None,
    dataset_reader: Callable[[str], TeachingData] | None = None,
) -> Trainer:
    """The one place where a run's parts are chosen. The CLI passes a simulated teacher (or
    none: the config's), the service's worker its database feedback source, metrics sink, a
    hook that records each checkpoint and the reader of its own runs' datasets (``init_from``)."""
    cfg = check_config(cfg)
    keep_freed_memory()  # process-wide: every caller that trains (worker, CLI, grid cell) gets it
    demos, file_expert_return = load_demos(cfg)
    expert_return = expert_mean_return(cfg.task) or file_expert_return
    seeds = np.random.SeedSequence([cfg.seed, 1]).generate_state(3)
    env = make_env(cfg.task, int(seeds[0]))
    eval_env = make_env(cfg.task, int(seeds[1]))
    if feedback is None:
        feedback = make_teacher(cfg.teacher, int(seeds[2]))
    if selector is None:
        selector = SELECTORS[cfg.feedback.selection]()
    config_dict = to_dict(cfg)

    def checkpoint(trainer: Trainer) -> None:
        if run_dir is not None:
            path = save_checkpoint(run_dir, config_dict, trainer.state_dict())
            if on_checkpoint is not None:
                on_checkpoint(trainer, path)

    if run_dir is not None:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / CONFIG_NAME).write_text(json.dumps(config_dict, indent=2) + "\n")
    # One cache for every method that pre-trains on state entropy (the paper shares it).
    cache = PretrainCache(pretrain_cache_path(cfg)) if shares_pretraining(cfg) else None
    log = MetricsLog(run_dir / METRICS_NAME if run_dir is not None else None, metrics_sink)
    algorithm = ALGORITHMS[cfg.method]
    trainer = Trainer(cfg, env, eval_env, feedback, selector, algorithm, demos, expert_return, log, checkpoint, cache)
    if cfg.init_from is not None:
        trainer.init_from = dataset_loader(cfg, env.obs_dim, env.act_dim, dataset_reader)
    return trainer


def config_of_run(run_dir: Path) -> RunConfig:
    path = run_dir / CONFIG_NAME
    if not path.is_file():
        raise ConfigError(f"RUN_DIR: {run_dir} is not a run folder (no {CONFIG_NAME})")
    return from_dict(RunConfig, json.loads(path.read_text()))


def resume_trainer(
    run_dir: Path,
    steps: int | None = None,
    feedback: FeedbackSource | None = None,
    metrics_sink: MetricsSink | None = None,
    on_checkpoint: Callable[[Trainer, Path], None] | None = None,
    config: RunConfig | None = None,
) -> Trainer:
    """Rebuild a run from its folder (or ``config``) and restore its last checkpoint; it
    continues from there."""
    cfg = config if config is not None else config_of_run(run_dir)
    if steps is not None:
        cfg = replace(cfg, steps=steps)
    try:
        state = load_checkpoint(run_dir)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--out: {exc}") from None
    trainer = build_trainer(cfg, run_dir, feedback, metrics_sink=metrics_sink, on_checkpoint=on_checkpoint)
    if not trainer.sac.compatible(state["trainer"]["sac"]):
        raise ConfigError(f"--out: {run_dir} was written by an incompatible version of the learner; start a new run")
    trainer.load_state_dict(state["trainer"])
    trainer.log.truncate_after(trainer.env_steps)
    return trainer
