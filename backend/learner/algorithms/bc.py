"""Behaviour cloning: the actor is fitted to the demonstrations before the first environment
step (the initialisation of BC+PEBBLE and of D-REX's noisy policy)."""

from __future__ import annotations

import numpy as np
import torch

from backend.learner.config import BCConfig
from backend.learner.demo_buffer import DemoBuffer
from backend.learner.networks import SquashedGaussianActor


def behaviour_clone(
    actor: SquashedGaussianActor, demos: DemoBuffer, cfg: BCConfig, rng: np.random.Generator
) -> list[float]:
    """Fit the actor's mean action tanh(mu(s)) to the demonstrated actions (mean squared error)
    for ``cfg.steps`` Adam steps; returns the loss of every step.

    Why not the log-likelihood: scripted experts act at exactly +-1, where atanh is infinite;
    clipped to +-(1 - 1e-4) (``ldre.action_clip``) their actions sit at atanh = +-5, and the
    likelihood is then won mostly by shrinking the standard deviation (measured: the mean action's
    error *grew* over 400 steps). The squared error moves the means, and leaves the spread that
    SAC's exploration starts from; it needs no clip, so behaviour cloning reads no LDRE setting."""
    if len(demos) == 0 or cfg.steps == 0:
        return []
    opt = torch.optim.Adam(actor.parameters(), lr=cfg.lr)
    losses = []
    for _ in range(cfg.steps):
        obs, act = demos.sample(cfg.batch_size, rng)
        loss = (actor.mean_action(obs) - act.clamp(-1.0, 1.0)).pow(2).sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses
