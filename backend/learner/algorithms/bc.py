"""Behaviour cloning: the actor is fitted to the demonstrations before the first environment
step (the initialisation of BC+PEBBLE and of D-REX's noisy policy)."""

from __future__ import annotations

import numpy as np
import torch

from backend.learner.config import BCConfig
from backend.learner.demo_buffer import DemoBuffer
from backend.learner.networks import SquashedGaussianActor


def behaviour_clone(
    actor: SquashedGaussianActor, demos: DemoBuffer, cfg: BCConfig, action_clip: float, rng: np.random.Generator
) -> list[float]:
    """Maximise log pi(a|s) of demonstrated (s, a) pairs for ``cfg.steps`` Adam steps (actions
    clipped to +-``action_clip``: experts act at exactly +-1, where atanh is infinite). Returns
    the loss of every step."""
    if len(demos) == 0 or cfg.steps == 0:
        return []
    opt = torch.optim.Adam(actor.parameters(), lr=cfg.lr)
    losses = []
    for _ in range(cfg.steps):
        obs, act = demos.sample(cfg.batch_size, rng)
        loss = -actor.log_prob(obs, act, action_clip).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses
