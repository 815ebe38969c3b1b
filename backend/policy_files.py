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
from backend.learner.snapshots import PolicyChoice


class NoPolicyError(ValueError):
    """The run has no checkpoint to take a policy from (yet)."""


def _chosen(state: dict[str, Any], which: PolicyChoice) -> tuple[dict[str, Any] | None, int, dict[str, Any]]:
    """The chosen actor's weights (None: the checkpoint's own), its env steps, and what to say of it."""
    trainer = state["trainer"]
    snaps = trainer.get("snapshots") or {}
    snap = snaps.get(which.value)
    if snap is None:
        if which is PolicyChoice.BEST and "snapshots" not in trainer:
            raise NoPolicyError("this checkpoint is from before evaluations kept their policies: only the latest")
        if which is PolicyChoice.BEST:
            raise NoPolicyError("no evaluation yet, so there is no best policy to export")
        return None, int(trainer["env_steps"]), {"which": which.value, "evaluated": False}
    said = {"which": which.value, "evaluated": True, "success": snap["success"], "return": snap["return"]}
    return snap["actor"], int(snap["env_steps"]), said


def export_from_state(
    cfg: RunConfig, state: dict[str, Any], source: str, out: Path, which: PolicyChoice = PolicyChoice.LATEST
) -> dict[str, Any]:
    """Writes the chosen policy of a loaded checkpoint; returns its metadata."""
    actor_state, env_steps, said = _chosen(state, which)
    env = make_env(cfg.task, 0)
    try:
        low, high = env.native_action_bounds()
        sac = SAC(env.obs_dim, env.act_dim, cfg.sac, torch.device("cpu"), seed=0)
        sac.load_state_dict(state["trainer"]["sac"])
        if actor_state is not None:
            sac.actor.load_state_dict(actor_state)
        info = PolicyInfo(
            task=cfg.task,
            env_id=env.env_id,
            obs_dim=env.obs_dim,
            action_low=[float(x) for x in np.asarray(low)],
            action_high=[float(x) for x in np.asarray(high)],
            method=cfg.method.value,
            env_steps=env_steps,
            source=f"{source}, {which.value} policy",
        )
    finally:
        env.close()
    export_policy(sac.actor, info, out)
    return {"path": str(out), "bytes": out.stat().st_size, **info.__dict__, **said}


def export_run_dir_policy(run_dir: Path, out: Path, which: PolicyChoice = PolicyChoice.LATEST) -> dict[str, Any]:
    from backend.compose import config_of_run

    cfg = config_of_run(run_dir)
    if not (run_dir / CHECKPOINT_NAME).is_file():
        raise NoPolicyError(f"{run_dir} has no checkpoint yet: nothing has been trained to export")
    return export_from_state(cfg, load_checkpoint(run_dir), f"run folder {run_dir}", out, which)


def export_service_policy(
    cfg: RunConfig, run_dir: Path, run_id: int, out: Path, which: PolicyChoice = PolicyChoice.LATEST
) -> dict[str, Any]:
    if not (run_dir / CHECKPOINT_NAME).is_file():
        raise NoPolicyError(f"run {run_id} has no checkpoint yet: nothing has been trained to export")
    return export_from_state(cfg, load_checkpoint(run_dir), f"service run {run_id}", out, which)
