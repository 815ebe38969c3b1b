"""Demonstration (s, a) pairs for the demonstration loss; grows as teachers add demos."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from backend.learner.trajectory import Trajectory


class DemoBuffer:
    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.trajectories: list[Trajectory] = []
        self.obs = torch.zeros(0, device=device)
        self.actions = torch.zeros(0, device=device)

    def add(self, demos: list[Trajectory]) -> None:
        if not demos:
            return
        self.trajectories.extend(demos)
        self.obs = torch.as_tensor(np.concatenate([d.obs for d in self.trajectories]), dtype=torch.float32).to(
            self.device
        )
        self.actions = torch.as_tensor(np.concatenate([d.actions for d in self.trajectories]), dtype=torch.float32).to(
            self.device
        )

    def __len__(self) -> int:
        return len(self.trajectories)

    def sample(self, n: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.from_numpy(rng.integers(0, self.obs.shape[0], size=n)).to(self.device)
        return self.obs.index_select(0, idx), self.actions.index_select(0, idx)

    def state_dict(self) -> dict[str, Any]:
        return {"trajectories": self.trajectories}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.trajectories = []
        self.add(list(state["trajectories"]))
