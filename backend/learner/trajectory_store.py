"""The run's own trajectories, by id: candidates for queries and the data of preferences."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from backend.learner.imported import IMPORTED
from backend.learner.trajectory import Trajectory


def distinct(ids: Sequence[int], device: torch.device) -> tuple[list[int], torch.Tensor]:
    """The distinct ids of ``ids`` in first-seen order, and where each of ``ids`` is among them:
    ``returns(distinct)[where]`` is ``returns(ids)``.

    Why: a minibatch of preferences names the same trajectory many times (queries pair the
    ``feedback.pool_size`` most recent trajectories, and the pools of successive rounds overlap),
    so a loss that runs each of them through the networks once per mention repeats much of its
    work (about 40 % of PEBBLE's reward update at 160 labels: ``bench/reward_update.py``). The
    gradient is the same sum, in another order, so it agrees to rounding only."""
    first: dict[int, int] = {}
    where = [first.setdefault(i, len(first)) for i in ids]
    return list(first), torch.tensor(where, dtype=torch.long, device=device)


class TrajectoryStore:
    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.trajectories: list[Trajectory] = []
        self._obs: list[torch.Tensor] = []
        self._act: list[torch.Tensor] = []

    def add(self, traj: Trajectory) -> int:
        traj.traj_id = len(self.trajectories)
        self.trajectories.append(traj)
        self._obs.append(torch.as_tensor(traj.obs, dtype=torch.float32, device=self.device))
        self._act.append(torch.as_tensor(traj.actions, dtype=torch.float32, device=self.device))
        return traj.traj_id

    def __len__(self) -> int:
        return len(self.trajectories)

    def __getitem__(self, traj_id: int) -> Trajectory:
        return self.trajectories[traj_id]

    def recent_ids(self, n: int) -> list[int]:
        """The ``n`` most recent of the run's own trajectories (imported ones are never asked about)."""
        out: list[int] = []
        for i in range(len(self) - 1, -1, -1):
            if len(out) == n:
                break
            if IMPORTED not in self.trajectories[i].meta:
                out.append(i)
        return out[::-1]

    def gather(self, ids: list[int]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Concatenated steps of the given trajectories, each step's segment index, lengths."""
        obs = torch.cat([self._obs[i] for i in ids])
        act = torch.cat([self._act[i] for i in ids])
        lengths = torch.tensor([self._obs[i].shape[0] for i in ids], device=self.device)
        segments = torch.repeat_interleave(torch.arange(len(ids), device=self.device), lengths)
        return obs, act, segments, lengths.to(torch.float32)

    def state_dict(self, own_only: bool = False) -> dict[str, Any]:
        """``own_only``: without the imported trajectories (what a shared pre-training cache holds)."""
        if own_only:
            return {"trajectories": [t for t in self.trajectories if IMPORTED not in t.meta]}
        return {"trajectories": self.trajectories}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.trajectories = []
        self._obs = []
        self._act = []
        for t in state["trajectories"]:
            self.add(t)
