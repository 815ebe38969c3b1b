"""Computing -phi at sampling time is the same as relabelling the whole buffer after every
LDRE update (Algorithm 1, step 2)."""

import copy

import numpy as np
import torch

from backend.learner.config import LDREConfig, SACConfig
from backend.learner.ldre import LDRE
from backend.learner.replay import ReplayBuffer
from backend.learner.rewards import LDREReward
from backend.learner.sac import SAC, Batch
from backend.learner.trajectory_store import TrajectoryStore

OBS, ACT = 4, 2


def _filled_buffer(rng: np.random.Generator, n: int = 500) -> ReplayBuffer:
    buf = ReplayBuffer(OBS, ACT, 1000, torch.device("cpu"))
    for _ in range(n):
        buf.add(rng.normal(size=OBS), rng.uniform(-1, 1, ACT), rng.normal(size=OBS), False, 0.0)
    return buf


class RelabelledBuffer:
    """The literal reading of Algorithm 1: a reward column rewritten after each LDRE update."""

    def __init__(self, buf: ReplayBuffer, ldre: LDRE) -> None:
        self.buf = buf
        self.ldre = ldre
        self.rewards = torch.zeros(buf.capacity)

    def relabel(self) -> None:
        with torch.no_grad():
            n = self.buf.size
            self.rewards[:n] = -self.ldre.phi(self.buf.obs[:n], self.buf.actions[:n])


def test_sampling_time_rewards_equal_relabelled_buffer_through_training() -> None:
    rng_data = np.random.default_rng(0)
    buf = _filled_buffer(rng_data)
    torch.manual_seed(0)
    ldre = LDRE(OBS, ACT, LDREConfig(hidden_sizes=(16, 16)), torch.device("cpu"))
    sac_a = SAC(OBS, ACT, SACConfig(hidden_sizes=(32, 32), batch_size=64), torch.device("cpu"), seed=1)
    sac_b = copy.deepcopy(sac_a)
    relabelled = RelabelledBuffer(buf, ldre)
    on_demand = LDREReward(ldre)
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    demo_obs, demo_act = torch.randn(64, OBS), torch.rand(64, ACT) * 2 - 1
    store = TrajectoryStore(torch.device("cpu"))
    for step in range(30):
        if step % 5 == 0:
            # An LDRE update changes phi; the literal version then relabels everything.
            t = buf.sample(64, np.random.default_rng(step))
            ldre.update((t.obs, t.actions), (demo_obs, demo_act), [], store, sac_a.actor)
            relabelled.relabel()
        ta = buf.sample(64, rng_a)
        tb = buf.sample(64, rng_b)
        ra = on_demand(ta)
        rb = relabelled.rewards.index_select(0, tb.idx)
        torch.testing.assert_close(ra, rb)
        sac_a.update(Batch(ta.obs, ta.actions, ra, ta.next_obs, ta.not_done))
        sac_b.update(Batch(tb.obs, tb.actions, rb, tb.next_obs, tb.not_done))
    for pa, pb in zip(sac_a.actor.parameters(), sac_b.actor.parameters(), strict=True):
        torch.testing.assert_close(pa, pb)
    for pa, pb in zip(sac_a.critic.parameters(), sac_b.critic.parameters(), strict=True):
        torch.testing.assert_close(pa, pb)
