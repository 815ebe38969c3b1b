"""Reward models: what SAC trains on. Each computes rewards of sampled transitions on demand."""

from __future__ import annotations

from typing import Any, Protocol

import torch

from backend.learner.ldre import LDRE
from backend.learner.replay import ReplayBuffer, Transitions


class RewardModel(Protocol):
    def __call__(self, batch: Transitions) -> torch.Tensor:
        """(B,) rewards of the sampled transitions under the current model."""


class LDREReward:
    """The AILP policy reward -phi(s, a) (section 4.4), always from the current phi."""

    def __init__(self, ldre: LDRE) -> None:
        self.ldre = ldre

    @torch.no_grad()
    def __call__(self, batch: Transitions) -> torch.Tensor:
        return -self.ldre.phi(batch.obs, batch.actions)


class StateEntropyReward:
    """PEBBLE's unsupervised reward: distance of s to its k-th nearest neighbour among the
    replay's states (as BPref does), divided by a running standard deviation of that distance."""

    def __init__(self, replay: ReplayBuffer, k: int, chunk: int = 10_000) -> None:
        self.replay = replay
        self.k = k
        self.chunk = chunk
        self.count = 0.0
        self.mean = 0.0
        self.m2 = 0.0

    @torch.no_grad()
    def knn_distance(self, states: torch.Tensor) -> torch.Tensor:
        n = self.replay.size
        dists = []
        for start in range(0, n, self.chunk):
            ref = self.replay.obs[start : min(n, start + self.chunk)]
            dists.append(torch.cdist(states, ref))
        all_d = torch.cat(dists, dim=1)
        # The k+1-th smallest: a state is its own 0-distance neighbour when it is in the buffer.
        # topk is ~8x faster than kthvalue here (bench: 5 ms vs 40 ms for 512 x 10k).
        k = min(self.k + 1, all_d.shape[1])
        return all_d.topk(k, dim=1, largest=False).values[:, -1]

    def _update_stats(self, x: torch.Tensor) -> None:
        # Chan's parallel update of a running mean and variance.
        b = float(x.numel())
        bm = float(x.mean())
        bv = float(x.var(unbiased=False)) if x.numel() > 1 else 0.0
        delta = bm - self.mean
        tot = self.count + b
        self.mean += delta * b / tot
        self.m2 += bv * b + delta * delta * self.count * b / tot
        self.count = tot

    @torch.no_grad()
    def __call__(self, batch: Transitions) -> torch.Tensor:
        d = self.knn_distance(batch.obs)
        self._update_stats(d)
        std = max((self.m2 / max(self.count, 1.0)) ** 0.5, 1e-8)
        return d / std

    def state_dict(self) -> dict[str, Any]:
        return {"count": self.count, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.count, self.mean, self.m2 = float(state["count"]), float(state["mean"]), float(state["m2"])
