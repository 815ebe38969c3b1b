"""Replay buffer of transitions, stored as preallocated contiguous tensors.

Rewards are deliberately *not* stored for learning: the reward of a sampled transition is
computed when it is sampled, from the current reward model, which is the same as relabelling
the whole buffer after every LDRE update (``tests/learner/test_relabel.py`` proves it).
The true environment reward is kept in a separate column only for the true-reward SAC
reference; the AILP learner never reads it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch


@dataclass(frozen=True)
class Transitions:
    idx: torch.Tensor
    obs: torch.Tensor
    actions: torch.Tensor
    next_obs: torch.Tensor
    not_done: torch.Tensor


class ReplayBuffer:
    def __init__(self, obs_dim: int, act_dim: int, capacity: int, device: torch.device) -> None:
        self.capacity = int(capacity)
        self.device = device
        self.obs = torch.zeros(capacity, obs_dim, device=device)
        self.actions = torch.zeros(capacity, act_dim, device=device)
        self.next_obs = torch.zeros(capacity, obs_dim, device=device)
        self.not_done = torch.zeros(capacity, device=device)
        self.env_rewards = torch.zeros(capacity, device=device)
        self.size = 0
        self.pos = 0
        self.adds = 0
        """Transitions ever added (a slot's content changes when this passes it by a lap)."""

    def add(
        self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, terminated: bool, env_reward: float
    ) -> None:
        i = self.pos
        self.obs[i] = torch.as_tensor(obs, dtype=torch.float32)
        self.actions[i] = torch.as_tensor(action, dtype=torch.float32)
        self.next_obs[i] = torch.as_tensor(next_obs, dtype=torch.float32)
        self.not_done[i] = 0.0 if terminated else 1.0
        self.env_rewards[i] = float(env_reward)
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.adds += 1

    def sample(self, batch_size: int, rng: np.random.Generator) -> Transitions:
        idx = torch.from_numpy(rng.integers(0, self.size, size=batch_size)).to(self.device)
        return Transitions(
            idx=idx,
            obs=self.obs.index_select(0, idx),
            actions=self.actions.index_select(0, idx),
            next_obs=self.next_obs.index_select(0, idx),
            not_done=self.not_done.index_select(0, idx),
        )

    def state_dict(self) -> dict[str, Any]:
        n = self.size
        return {
            "obs": self.obs[:n].clone(),
            "actions": self.actions[:n].clone(),
            "next_obs": self.next_obs[:n].clone(),
            "not_done": self.not_done[:n].clone(),
            "env_rewards": self.env_rewards[:n].clone(),
            "size": self.size,
            "pos": self.pos,
            "adds": self.adds,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        if n > self.capacity:
            raise ValueError(f"checkpoint holds {n} transitions, buffer capacity is {self.capacity}")
        for name in ("obs", "actions", "next_obs", "not_done", "env_rewards"):
            getattr(self, name)[:n] = state[name].to(self.device)
        self.size = n
        self.pos = int(state["pos"])
        self.adds = int(state.get("adds", n))  # checkpoints before it: as if never wrapped
