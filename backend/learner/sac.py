"""Soft Actor-Critic with the paper's Table 2 settings.

Written here rather than taken from stable-baselines3 so that (a) the reward is computed at
sampling time from the current LDRE, (b) both critics run as one batched network, and
(c) every piece of state is in our hands for exact checkpoint/resume. ``bench/throughput.py``
compares its speed with stable-baselines3's SAC at the same settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from backend.learner.config import SACConfig
from backend.learner.networks import SquashedGaussianActor, TwinCritic
from backend.learner.precision import compute_dtype


@dataclass(frozen=True)
class Batch:
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    not_done: torch.Tensor


class IncompatibleStateError(ValueError):
    """Saved state written by a different network or optimiser layout."""


class SAC:
    def __init__(self, obs_dim: int, act_dim: int, cfg: SACConfig, device: torch.device, seed: int) -> None:
        self.cfg = cfg
        self.device = device
        self.act_dim = act_dim
        self.obs_dim = obs_dim
        self.generator = torch.Generator(device=device)
        self.generator.manual_seed(seed)
        self.compute_dtype = compute_dtype(cfg.precision, device)
        torch.manual_seed(seed)  # parameter initialisation
        self.actor = SquashedGaussianActor(
            obs_dim, act_dim, cfg.hidden_sizes, cfg.log_std_bounds, self.compute_dtype
        ).to(device)
        self._new_critics()
        self.log_temperature = torch.tensor(math.log(cfg.init_temperature), device=device, requires_grad=True)
        self.target_entropy = -float(act_dim)
        # Actor and temperature share one Adam: Adam is per-parameter, so this is the same
        # maths as two optimisers, with one backward pass and one fused step instead of two.
        self.actor_opt = self._adam([*self.actor.parameters(), self.log_temperature])
        self.updates = 0

    def _new_critics(self) -> None:
        def critic() -> TwinCritic:
            return TwinCritic(self.obs_dim, self.act_dim, self.cfg.hidden_sizes, 2, self.compute_dtype)

        self.critic = critic().to(self.device)
        self.critic_target = critic().to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.critic_opt = self._adam(self.critic.parameters())
        self._online_params: list[torch.Tensor] = list(self.critic.parameters())
        self._target_params: list[torch.Tensor] = list(self.critic_target.parameters())

    def _adam(self, params: Any) -> torch.optim.Adam:
        # One fused kernel per step instead of a Python loop over parameters.
        return torch.optim.Adam(params, lr=self.cfg.lr, betas=self.cfg.betas, fused=self.cfg.fused_adam)

    @property
    def temperature(self) -> torch.Tensor:
        return self.log_temperature.exp()

    @torch.inference_mode()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).unsqueeze(0)
        a = self.actor.mean_action(o) if deterministic else self.actor.sample_action(o, self.generator)
        return a.squeeze(0).cpu().numpy().astype(np.float64)

    def reset_critic(self) -> None:
        """Fresh critics after reward-free pre-training (as PEBBLE does at the first feedback)."""
        self._new_critics()

    def update(self, batch: Batch) -> dict[str, float]:
        cfg = self.cfg
        temperature = self.temperature.detach()
        metrics = self._critic_step(batch, temperature)
        if self.updates % cfg.actor_update_interval == 0:
            metrics.update(self._actor_step(batch, temperature))
        if self.updates % cfg.target_update_interval == 0:
            with torch.no_grad():
                torch._foreach_lerp_(self._target_params, self._online_params, cfg.tau)
        self.updates += 1
        return metrics

    def _critic_step(self, batch: Batch, temperature: torch.Tensor) -> dict[str, float]:
        cfg = self.cfg
        with torch.no_grad():
            next_a, next_logp = self.actor.sample(batch.next_obs, self.generator)
            target_q = self.critic_target(batch.next_obs, next_a).min(0).values - temperature * next_logp
            target = batch.rewards + cfg.gamma * batch.not_done * target_q
        q = self.critic(batch.obs, batch.actions)
        critic_loss = F.mse_loss(q, target.unsqueeze(0).expand_as(q), reduction="none").mean(1).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        return {"train/critic_loss": critic_loss.item()}

    def _actor_step(self, batch: Batch, temperature: torch.Tensor) -> dict[str, float]:
        # The critic is frozen here so that backward computes no critic weight gradients.
        self.critic.requires_grad_(False)
        a, logp = self.actor.sample(batch.obs, self.generator)
        q_pi = self.critic(batch.obs, a).min(0).values
        self.critic.requires_grad_(True)
        actor_loss = (temperature * logp - q_pi).mean()
        # temperature is detached in the actor loss and logp in the temperature loss, so the sum's
        # gradient is each loss's gradient on its own parameters.
        temperature_loss = (self.log_temperature * (-logp.detach() - self.target_entropy)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        (actor_loss + temperature_loss).backward()
        self.actor_opt.step()
        return {
            "train/actor_loss": actor_loss.item(),
            "train/sac_temperature": float(temperature),
            "train/entropy": -logp.detach().mean().item(),
        }

    def layout(self) -> dict[str, Any]:
        """The shape of this agent's state: saved state from another layout cannot be loaded."""
        return {
            "actor": {k: list(v.shape) for k, v in self.actor.state_dict().items()},
            "critic": {k: list(v.shape) for k, v in self.critic.state_dict().items()},
            "actor_opt": [len(g["params"]) for g in self.actor_opt.param_groups],
            "critic_opt": [len(g["params"]) for g in self.critic_opt.param_groups],
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "layout": self.layout(),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_temperature.detach().clone(),  # the key of existing checkpoints
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
            "generator": self.generator.get_state(),
        }

    def compatible(self, state: dict[str, Any]) -> bool:
        return bool(state.get("layout") == self.layout())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if not self.compatible(state):
            raise IncompatibleStateError("saved SAC state has another layout (networks or optimisers)")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_temperature.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.updates = int(state["updates"])
        self.generator.set_state(state["generator"])
