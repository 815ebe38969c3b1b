"""The best policy is kept: a later, worse evaluation never replaces it."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from backend.compose import build_trainer
from backend.learner.checkpoint import load_checkpoint
from backend.learner.snapshots import PolicyChoice, SnapshotKeeper
from backend.policy_files import export_run_dir_policy
from tests.conftest import tiny_config


def _set(actor: torch.nn.Linear, value: float) -> None:
    with torch.no_grad():
        actor.weight.fill_(value)


def test_a_fall_after_the_peak_keeps_the_peaks_weights() -> None:
    actor, keeper = torch.nn.Linear(2, 2), SnapshotKeeper()
    for step, (success, ret) in enumerate([(0.2, 10.0), (1.0, 50.0), (0.0, 5.0), (1.0, 40.0), (1.0, 60.0), (0.1, 1.0)]):
        _set(actor, float(step))
        keeper.offer(actor, env_steps=1000 * step, learning_steps=900 * step, success=success, ret=ret)
        if step == 3:  # as successful as the peak, with less return: the peak stays
            assert keeper.best is not None and keeper.best.env_steps == 1000
    assert keeper.best is not None and keeper.latest is not None
    assert (keeper.best.env_steps, keeper.best.success, keeper.best.mean_return) == (4000, 1.0, 60.0)
    assert torch.equal(keeper.best.actor["weight"], torch.full((2, 2), 4.0))  # a copy, not the live weights
    assert keeper.latest.env_steps == 5000 and torch.equal(keeper.latest.actor["weight"], torch.full((2, 2), 5.0))
    again = SnapshotKeeper()
    again.load_state_dict(keeper.state_dict())
    assert again.best == keeper.best and again.latest == keeper.latest
    old = SnapshotKeeper()
    old.load_state_dict(None)  # a checkpoint from before snapshots
    assert old.best is None and old.latest is None


def test_a_run_keeps_its_best_evaluation_and_exports_it(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, steps=600)
    run = tmp_path / "run"
    trainer = build_trainer(cfg, run)
    trainer.train()
    evals = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if "eval/success" in line]
    assert len(evals) >= 2 and evals[0]["eval/new_best"] == 1.0
    best = max(evals, key=lambda e: (e["eval/success"], e["eval/return"]))  # max() keeps the first of equals
    snaps = load_checkpoint(run)["trainer"]["snapshots"]
    assert snaps["best"]["env_steps"] == best["env_steps"]
    assert snaps["latest"]["env_steps"] == evals[-1]["env_steps"]
    info = export_run_dir_policy(run, tmp_path / "best.pt", PolicyChoice.BEST)
    assert (info["which"], info["env_steps"], info["success"]) == ("best", best["env_steps"], best["eval/success"])
    policy = torch.jit.load(str(tmp_path / "best.pt"))
    trainer.sac.actor.load_state_dict(snaps["best"]["actor"])
    obs = torch.randn(50, trainer.env.obs_dim)
    with torch.no_grad():
        assert torch.allclose(policy.normalized(obs), trainer.sac.actor.mean_action(obs), atol=1e-6)
