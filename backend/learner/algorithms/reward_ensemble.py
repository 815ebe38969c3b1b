"""PEBBLE's reward model (Lee et al. 2021, B-Pref's code): an ensemble of MLPs r(s, a), each
3 x 256 with LeakyReLU and a tanh output, trained with the Bradley-Terry cross-entropy on the
summed rewards of the two trajectories of each label (equal: target 1/2; skip: never used)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from backend.learner.config import PebbleConfig
from backend.learner.expansion import Comparison
from backend.learner.precision import compute_dtype
from backend.learner.trajectory_store import TrajectoryStore, distinct


def _member(in_dim: int, hidden: tuple[int, ...], inplace: bool = True) -> nn.Sequential:
    """``inplace``: the LeakyReLU overwrites the product's output. A reward update runs every
    step of every labelled trajectory through the members (128 pairs of 250 steps: 64,000 rows,
    a 64 MiB activation per layer, above glibc's mmap threshold), so each fresh activation is
    page-faulted memory; in place, an epoch took 14-16 % less (``bench/reward_update.py``;
    issue 24). The numbers are the same: LeakyReLU's backward reads the sign of its output, which
    is its input's sign (``test_pebble.py`` holds a training run to that, bitwise)."""
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.LeakyReLU(inplace=inplace)]
        d = h
    layers += [nn.Linear(d, 1), nn.Tanh()]
    return nn.Sequential(*layers)


class RewardEnsemble:
    def __init__(self, obs_dim: int, act_dim: int, cfg: PebbleConfig, device: torch.device, seed: int) -> None:
        self.cfg = cfg
        self.device = device
        gen_state = torch.get_rng_state()
        torch.manual_seed(seed)  # its own initialisation, independent of SAC's
        self.members = nn.ModuleList(_member(obs_dim + act_dim, cfg.hidden_sizes) for _ in range(cfg.ensemble_size))
        self._linears = [[m for m in member.modules() if isinstance(m, nn.Linear)] for member in self.members]
        """Each member's linear layers, first to last (what a bfloat16 forward multiplies)."""
        torch.set_rng_state(gen_state)
        self.members.to(device)
        self.opt = torch.optim.Adam(self.members.parameters(), lr=cfg.lr)
        self.compute_dtype = compute_dtype(cfg.precision, device, "pebble.precision")
        self.updates = 0
        """Reward updates done (0: never trained)."""

    def member_rewards(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(E, B) per-step rewards of each member."""
        x = torch.cat([obs, actions], dim=-1)
        if self.compute_dtype == torch.float32:
            return torch.stack([m(x).squeeze(-1) for m in self.members])
        return torch.stack([self._mixed(linears, x) for linears in self._linears])

    def _mixed(self, linears: list[nn.Linear], x: torch.Tensor) -> torch.Tensor:
        """A member with its hidden-to-hidden products in ``compute_dtype``, as SAC's networks
        (``networks.py``): the first and last layers stay float32, autograd casts gradients back."""
        dt = self.compute_dtype
        first, *inner, last = linears
        h = F.leaky_relu(first(x), inplace=True).to(dt)
        for layer in inner:
            h = F.leaky_relu(F.linear(h, layer.weight.to(dt), layer.bias.to(dt)), inplace=True)
        return torch.tanh(F.linear(h.float(), last.weight, last.bias)).squeeze(-1)

    @torch.no_grad()
    def reward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(B,) the ensemble's mean reward: what SAC trains on."""
        return self.member_rewards(obs, actions).mean(0)

    def _returns(self, ids: Sequence[int], store: TrajectoryStore) -> torch.Tensor:
        obs, actions, segments, lengths = store.gather(list(ids))
        per_step = self.member_rewards(obs, actions)
        return torch.zeros(per_step.shape[0], lengths.shape[0], device=obs.device).index_add(1, segments, per_step)

    @torch.no_grad()
    def returns(self, ids: Sequence[int], store: TrajectoryStore) -> np.ndarray:
        """(E, n) each member's summed return of the stored trajectories."""
        return self._returns(ids, store).cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def step_rewards(self, ids: Sequence[int], store: TrajectoryStore) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """Per trajectory: the members' mean reward at each step, and their standard deviation."""
        obs, actions, _, lengths = store.gather(list(ids))
        per_step = self.member_rewards(obs, actions).cpu().numpy().astype(np.float64)  # (E, steps)
        cuts = np.cumsum(lengths.cpu().numpy().astype(int))[:-1]
        return list(zip(np.split(per_step.mean(0), cuts), np.split(per_step.std(0), cuts), strict=True))

    def loss(self, prefs: Sequence[Comparison], store: TrajectoryStore) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean cross-entropy over members and pairs, and each member's accuracy on strict labels."""
        ids, where = distinct([i for p in prefs for i in (p.first, p.second)], store.device)
        r = self._returns(ids, store)[:, where]
        diff = r[:, 0::2] - r[:, 1::2]  # (E, pairs): logit of P(first > second)
        target = torch.tensor([p.target for p in prefs], device=diff.device).expand_as(diff)
        loss = F.binary_cross_entropy_with_logits(diff, target)
        strict = target != 0.5
        correct = ((diff > 0) == (target > 0.5)) & strict
        acc = correct.sum(1).float() / strict.sum(1).clamp(min=1).float()
        return loss, acc

    def train(self, prefs: Sequence[Comparison], store: TrajectoryStore, rng: np.random.Generator) -> dict[str, float]:
        """Up to ``max_epochs`` epochs over ``prefs`` in minibatches, stopping once the mean
        training accuracy exceeds ``accuracy_stop`` (B-Pref)."""
        usable = list(prefs)
        if not usable:
            return {}
        bs = self.cfg.batch_size
        epochs, loss_v, acc_v = 0, 0.0, 0.0
        while epochs < self.cfg.max_epochs:
            epochs += 1
            order = rng.permutation(len(usable))
            losses, accs, weights = [], [], []
            for start in range(0, len(usable), bs):
                batch = [usable[k] for k in order[start : start + bs]]
                loss, acc = self.loss(batch, store)
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                self.opt.step()
                losses.append(loss.item())
                accs.append(float(acc.mean()))
                weights.append(len(batch))
            loss_v = float(np.average(losses, weights=weights))
            acc_v = float(np.average(accs, weights=weights))
            if acc_v > self.cfg.accuracy_stop:
                break
        self.updates += 1
        return {"train/reward_loss": loss_v, "train/reward_accuracy": acc_v, "train/reward_epochs": float(epochs)}

    def state_dict(self) -> dict[str, Any]:
        return {"members": self.members.state_dict(), "opt": self.opt.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.members.load_state_dict(state["members"])
        self.opt.load_state_dict(state["opt"])
        self.updates = int(state["updates"])
