"""Behaviour cloning and D-REX's automatic preferences."""

from __future__ import annotations

import numpy as np
import torch

from backend.demos import generate_demos
from backend.envs import make_env
from backend.envs.point_reach import _GreedyReacher
from backend.learner.algorithms.bc import behaviour_clone
from backend.learner.algorithms.drex import noisy_rollouts, rank_by_noise
from backend.learner.config import BCConfig, DemoKind
from backend.learner.demo_buffer import DemoBuffer
from backend.learner.expansion import Comparison
from backend.learner.networks import SquashedGaussianActor

CPU = torch.device("cpu")


def test_bc_loss_goes_down_and_the_clone_acts_like_the_expert() -> None:
    demos = generate_demos("point-reach", DemoKind.EXPERT, 5, seed=0)
    buf = DemoBuffer(CPU)
    buf.add(demos)
    torch.manual_seed(0)
    actor = SquashedGaussianActor(buf.obs.shape[1], buf.actions.shape[1], (64, 64), (-5.0, 2.0))
    with torch.no_grad():
        err_before = (actor.mean_action(buf.obs) - buf.actions).abs().mean()
    losses = behaviour_clone(actor, buf, BCConfig(steps=400, lr=1e-3, batch_size=128),
                             np.random.default_rng(0))  # fmt: skip
    assert len(losses) == 400
    assert np.mean(losses[-20:]) < 0.3 * np.mean(losses[:20])
    with torch.no_grad():
        err_after = (actor.mean_action(buf.obs) - buf.actions).abs().mean()
    assert err_after < 0.5 * err_before


def test_rank_by_noise_prefers_less_noise_and_skips_equal_levels() -> None:
    pairs = rank_by_noise([(0.0, 10), (0.5, 11), (0.5, 12), (1.0, 13)])
    assert Comparison(10, 11, 1.0) in pairs and Comparison(11, 13, 1.0) in pairs
    assert not any({c.first, c.second} == {11, 12} for c in pairs)  # same level: no preference
    assert len(pairs) == 5
    assert rank_by_noise([(1.0, 1), (0.0, 2)]) == [Comparison(1, 2, 0.0)]


def test_more_noise_gives_lower_returns_on_average() -> None:
    """The premise of D-REX, on an expert policy: rollouts at higher epsilon do worse."""
    env = make_env("point-reach", 0)
    expert = _GreedyReacher()
    rolls = noisy_rollouts(env, expert.act, (0.0, 1.0), 6, np.random.default_rng(0))
    assert [eps for eps, _ in rolls] == [0.0] * 6 + [1.0] * 6
    clean = np.mean([t.true_return for eps, t in rolls if eps == 0.0])
    noisy = np.mean([t.true_return for eps, t in rolls if eps == 1.0])
    assert clean > noisy + 10.0
