"""A run's trained policy as a file of its own (``learner/policy_export.py``), from a run folder
(``ailp train --out``) or from a service run's checkpoint: the one place both go through."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from backend.envs import make_env
from backend.learner.checkpoint import CHECKPOINT_NAME, load_checkpoint
from backend.learner.config import RunConfig
from backend.learner.policy_export import PolicyInfo, export_policy
from backend.learner.sac import SAC


class NoPolicyError(ValueError):
    """The run has no checkpoint to take a policy from (yet)."""


def export_from_state(cfg: RunConfig, state: dict[str, Any], source: str, out: Path) -> dict[str, Any]:
    """Writes the policy of a loaded checkpoint; returns its metadata."""
    env = make_env(cfg.task, 0)
    try:
        low, high = env.native_action_bounds()
        sac = SAC(env.obs_dim, env.act_dim, cfg.sac, torch.device("cpu"), seed=0)
        sac.load_state_dict(state["trainer"]["sac"])
        info = PolicyInfo(
            task=cfg.task,
            env_id=env.env_id,
            obs_dim=env.obs_dim,
            action_low=[float(x) for x in np.asarray(low)],
            action_high=[float(x) for x in np.asarray(high)],
            method=cfg.method.value,
            env_steps=int(state["trainer"]["env_steps"]),
            source=source,
        )
    finally:
        env.close()
    export_policy(sac.actor, info, out)
    return {"path": str(out), "bytes": out.stat().st_size, **info.__dict__}


def export_run_dir_policy(run_dir: Path, out: Path) -> dict[str, Any]:
    from backend.compose import config_of_run

    cfg = config_of_run(run_dir)
    if not (run_dir / CHECKPOINT_NAME).is_file():
        raise NoPolicyError(f"{run_dir} has no checkpoint yet: nothing has been trained to export")
    return export_from_state(cfg, load_checkpoint(run_dir), f"run folder {run_dir}", out)


def export_service_policy(cfg: RunConfig, run_dir: Path, run_id: int, out: Path) -> dict[str, Any]:
    if not (run_dir / CHECKPOINT_NAME).is_file():
        raise NoPolicyError(f"run {run_id} has no checkpoint yet: nothing has been trained to export")
    return export_from_state(cfg, load_checkpoint(run_dir), f"service run {run_id}", out)
