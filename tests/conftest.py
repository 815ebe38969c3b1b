import os
from dataclasses import replace
from pathlib import Path

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
torch.set_num_threads(1)

from backend.learner.config import (  # noqa: E402
    EvalConfig,
    FeedbackConfig,
    LDREConfig,
    PretrainConfig,
    RunConfig,
    SACConfig,
)


def tiny_config(tmp: Path, **overrides: object) -> RunConfig:
    """A point-reach run small enough to take seconds."""
    cfg = RunConfig(
        task="point-reach",
        seed=0,
        steps=400,
        demos=1,
        data_dir=str(tmp / "data"),
        checkpoint_interval=200,
        threads=1,
        sac=SACConfig(hidden_sizes=(32, 32), batch_size=32, buffer_capacity=20_000),
        ldre=LDREConfig(hidden_sizes=(16, 16), batch_size=32, pref_batch_size=4, update_interval=10),
        feedback=FeedbackConfig(prefs_per_round=4, query_interval=120, pool_size=6),
        pretrain=PretrainConfig(random_steps=80, entropy_steps=80),
        eval=EvalConfig(interval=200, episodes=2),
    )
    return replace(cfg, **overrides)  # type: ignore[arg-type]


@pytest.fixture
def tiny(tmp_path: Path) -> RunConfig:
    return tiny_config(tmp_path)
