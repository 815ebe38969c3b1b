"""SAC on the true environment reward: the reference a teaching method is measured against."""

from __future__ import annotations

import torch

from backend.learner.algorithms.base import Algorithm, DemoReading, MethodInfo
from backend.learner.config import Method
from backend.learner.replay import Transitions


class TrueRewardSAC(Algorithm):
    info = MethodInfo(
        Method.SAC,
        "SAC (true reward)",
        "Reference only: SAC on the environment's own reward; it takes no teaching.",
        sections=(),
        demonstrations=DemoReading.NEVER,
        uses_preferences=False,
        entropy_pretraining=False,
    )

    def reward(self, batch: Transitions) -> torch.Tensor:
        return self.t.replay.env_rewards.index_select(0, batch.idx)
