"""The log-density-ratio estimator phi(s, a) and its training (section 4.3).

Sign convention (see ``../shared/papers/ailp-notes.md`` section 1): eq. 8 as printed makes the
demonstrations the positive class, which estimates log q - log pi_k, while eqs. 5-7 need
phi = log pi_k - log q. We train the *policy (replay) samples as the positive class* and the
demonstrations as the negative class, so that phi -> log pi_k - log q, -phi is the AIRL reward
log D - log(1 - D) with D = P(expert), and R(xi) = sum_t log pi_k - phi estimates sum_t log q.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from backend.learner.config import LDREConfig
from backend.learner.expansion import Comparison
from backend.learner.networks import SquashedGaussianActor, mlp
from backend.learner.preferences import preference_loss
from backend.learner.trajectory_store import TrajectoryStore, distinct


class LDRE:
    def __init__(self, obs_dim: int, act_dim: int, cfg: LDREConfig, device: torch.device) -> None:
        self.cfg = cfg
        self.device = device
        self.net = mlp(obs_dim + act_dim, cfg.hidden_sizes, 1).to(device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.updates = 0

    def phi(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, actions], dim=-1)).squeeze(-1)

    def demo_loss(
        self,
        policy_obs: torch.Tensor,
        policy_act: torch.Tensor,
        demo_obs: torch.Tensor,
        demo_act: torch.Tensor,
    ) -> torch.Tensor:
        """BCE with replay samples as class 1 and demonstrations as class 0 (consistent eq. 8)."""
        logit_pi = self.phi(policy_obs, policy_act)
        logit_demo = self.phi(demo_obs, demo_act)
        return F.binary_cross_entropy_with_logits(
            logit_pi, torch.ones_like(logit_pi)
        ) + F.binary_cross_entropy_with_logits(logit_demo, torch.zeros_like(logit_demo))

    def gradient_penalty(
        self,
        policy: tuple[torch.Tensor, torch.Tensor],
        demo: tuple[torch.Tensor, torch.Tensor],
        mix: torch.Tensor,
    ) -> torch.Tensor:
        """Mean (|grad_x phi(x)| - 1)^2 at x = mix * demo + (1 - mix) * policy, per pair; the
        gradient is kept in the graph, so that the penalty trains phi."""
        x_pi, x_demo = torch.cat(policy, dim=-1), torch.cat(demo, dim=-1)
        x = (mix * x_demo + (1 - mix) * x_pi).detach().requires_grad_(True)
        (grad,) = torch.autograd.grad(self.net(x).sum(), x, create_graph=True)
        return ((grad.norm(dim=-1) - 1) ** 2).mean()

    def mean_returns(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        segments: torch.Tensor,
        lengths: torch.Tensor,
        actor: SquashedGaussianActor | None,
    ) -> torch.Tensor:
        """Per-step mean R(xi)/T = mean_t [log pi_k(a_t|s_t) - phi(s_t, a_t)] per trajectory.

        ``obs``/``actions`` are the steps of several trajectories concatenated; ``segments``
        gives each step's trajectory index. log pi_k comes from the current policy as a
        constant: gradients flow only into phi. ``actor=None`` drops the log pi term (ablation).
        """
        per_step = -self.phi(obs, actions)
        if actor is not None:
            with torch.no_grad():
                log_pi = actor.log_prob(obs, actions, self.cfg.action_clip)
            per_step = per_step + log_pi
        sums = torch.zeros(lengths.shape[0], device=obs.device).index_add(0, segments, per_step)
        return sums / lengths

    def pref_loss(
        self, prefs: Sequence[Comparison], store: TrajectoryStore, actor: SquashedGaussianActor
    ) -> torch.Tensor:
        ids, where = distinct([i for p in prefs for i in (p.first, p.second)], store.device)
        obs, actions, segments, lengths = store.gather(ids)
        r = self.mean_returns(obs, actions, segments, lengths, actor if self.cfg.use_log_pi else None)[where]
        return preference_loss(r[0::2], r[1::2], [p.target for p in prefs], self.cfg.pref_loss, self.cfg.margin)

    def update(
        self,
        policy_batch: tuple[torch.Tensor, torch.Tensor] | None,
        demo_batch: tuple[torch.Tensor, torch.Tensor] | None,
        prefs: Sequence[Comparison],
        store: TrajectoryStore,
        actor: SquashedGaussianActor,
        mix: torch.Tensor | None = None,
    ) -> dict[str, float]:
        """One gradient step on L_dem + alpha * L_pref (+ the gradient penalty at the points
        ``mix`` places between the two batches, (batch, 1) in [0, 1], when it is on); either
        part may be absent."""
        loss = torch.zeros((), device=self.device)
        metrics: dict[str, float] = {}
        if policy_batch is not None and demo_batch is not None:
            l_dem = self.demo_loss(*policy_batch, *demo_batch)
            loss = loss + l_dem
            metrics["train/ldre_demo_loss"] = l_dem.item()
            if self.cfg.gradient_penalty > 0 and mix is not None:
                gp = self.gradient_penalty(policy_batch, demo_batch, mix)
                loss = loss + self.cfg.gradient_penalty * gp
                metrics["train/ldre_gradient_penalty"] = gp.item()
        if prefs and self.cfg.alpha > 0:
            l_pref = self.pref_loss(prefs, store, actor)
            loss = loss + self.cfg.alpha * l_pref
            metrics["train/ldre_pref_loss"] = l_pref.item()
        if not metrics:
            return metrics
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.updates += 1
        return metrics

    @torch.no_grad()
    def trajectory_scores(self, ids: Sequence[int], store: TrajectoryStore, actor: SquashedGaussianActor) -> np.ndarray:
        """Per-step mean R(xi)/T of stored trajectories under the current estimate."""
        obs, actions, segments, lengths = store.gather(list(ids))
        r = self.mean_returns(obs, actions, segments, lengths, actor if self.cfg.use_log_pi else None)
        return r.cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def step_rewards(self, ids: Sequence[int], store: TrajectoryStore) -> list[np.ndarray]:
        """-phi(s, a) at every step of each stored trajectory (what the policy is rewarded with)."""
        obs, actions, _, lengths = store.gather(list(ids))
        r = (-self.phi(obs, actions)).cpu().numpy().astype(np.float64)
        return np.split(r, np.cumsum(lengths.cpu().numpy().astype(int))[:-1])

    def state_dict(self) -> dict[str, Any]:
        return {"net": self.net.state_dict(), "opt": self.opt.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.opt.load_state_dict(state["opt"])
        self.updates = int(state["updates"])
