"""Every method resumes exactly: a run checkpointed, its process gone, and resumed from the
checkpoint ends in the same state as one that never stopped."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import torch

from backend.compose import build_trainer, resume_trainer
from backend.learner.config import BCConfig, DrexConfig, Method, PebbleConfig
from backend.learner.trainer import Trainer
from tests.conftest import tiny_config


def _tensors(x: Any, prefix: str = "") -> dict[str, Any]:
    """Every tensor and number of a (nested) state dict, by path."""
    if isinstance(x, torch.Tensor):
        return {prefix: x}
    if isinstance(x, dict):
        return {k: v for key, val in x.items() for k, v in _tensors(val, f"{prefix}/{key}").items()}
    if isinstance(x, list | tuple):
        return {k: v for i, val in enumerate(x) for k, v in _tensors(val, f"{prefix}/{i}").items()}
    return {prefix: x} if isinstance(x, int | float | str) else {}


def _state(t: Trainer) -> dict[str, Any]:
    return _tensors(
        {"algo": t.algo.state_dict(), "actor": t.sac.actor.state_dict(), "critic": t.sac.critic.state_dict()}
    )


def _config(tmp: Path, method: Method, steps: int) -> Any:
    return replace(tiny_config(tmp, steps=steps, method=method),
                   pebble=PebbleConfig(hidden_sizes=(16, 16), max_epochs=3, poll_interval=10),
                   bc=BCConfig(steps=20), drex=DrexConfig(noise_levels=(0.0, 1.0), rollouts_per_level=1))  # fmt: skip


@pytest.mark.parametrize("method", list(Method), ids=str)
def test_a_resumed_run_equals_an_uninterrupted_one(tmp_path: Path, method: Method) -> None:
    straight = build_trainer(_config(tmp_path / "s", method, 400), tmp_path / "straight")
    straight.train()
    first = build_trainer(_config(tmp_path / "r", method, 200), tmp_path / "resumed")
    first.train()
    second = resume_trainer(tmp_path / "resumed", steps=400)
    assert second.env_steps == first.env_steps > 0 and second.started
    second.train()
    a, b = _state(straight), _state(second)
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], torch.Tensor):
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
        else:
            assert a[k] == b[k], k
    assert straight.env_steps == second.env_steps
