"""Reward models: what SAC trains on. Each computes rewards of sampled transitions on demand."""

from __future__ import annotations

from collections.abc import Callable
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


class CachedReward:
    """Rewards of replay transitions under a model that changes only at known moments (PEBBLE's
    ensemble, at a reward update): a transition's reward is computed when it is first sampled
    under the model's current ``version`` and kept until the version changes or its slot is
    written again. The same numbers as computing every sampled batch afresh (to the products'
    rounding, which may differ with the batch), for a fraction of the work: with a buffer of
    tens of thousands of transitions and batches of 512, most of a batch was already rewarded
    since the last reward update. (LDRE rewards change every ``ldre.update_interval`` steps, so
    AILP gains nothing from this.)"""

    def __init__(
        self,
        compute: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        version: Callable[[], int],
        replay: ReplayBuffer,
    ) -> None:
        self.compute = compute
        self.version = version
        self.replay = replay
        self.values = torch.zeros(replay.capacity, device=replay.device)
        self.version_of = torch.full((replay.capacity,), -1, dtype=torch.long, device=replay.device)
        """Per slot, the model version its value was computed under (-1: none)."""
        self.seen = replay.adds

    def _forget_rewritten(self) -> None:
        new, cap = self.replay.adds - self.seen, self.replay.capacity
        if new >= cap:
            self.version_of.fill_(-1)
        elif new > 0:
            slots = torch.arange(self.replay.pos - new, self.replay.pos, device=self.version_of.device) % cap
            self.version_of[slots] = -1
        self.seen = self.replay.adds

    @torch.no_grad()
    def __call__(self, batch: Transitions) -> torch.Tensor:
        self._forget_rewritten()
        v = self.version()
        stale = batch.idx[self.version_of.index_select(0, batch.idx) != v]
        if stale.numel():
            stale = torch.unique(stale)
            obs, actions = self.replay.obs.index_select(0, stale), self.replay.actions.index_select(0, stale)
            self.values[stale] = self.compute(obs, actions).to(self.values.dtype)
            self.version_of[stale] = v
        return self.values.index_select(0, batch.idx)

    def state_dict(self) -> dict[str, Any]:
        n = self.replay.size  # what a resumed run's batches would compute alike, kept so it need not
        return {"values": self.values[:n].clone(), "version_of": self.version_of[:n].clone(), "seen": self.seen}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = len(state["values"])
        self.values[:n] = state["values"].to(self.values.device)
        self.version_of[:n] = state["version_of"].to(self.version_of.device)
        self.seen = int(state["seen"])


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
