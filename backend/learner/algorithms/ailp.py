"""AILP (Taranovic et al. 2023) and its demonstrations-only special case, AIRL+SAC.

SAC trains on -phi(s, a) of the log-density-ratio estimator (``ldre.py``), which is updated
every ``ldre.update_interval`` environment steps on demonstrations (BCE) and on preferences
(alpha-weighted hinge on R(xi) = sum_t log pi_k - phi). The reward is computed when a batch is
sampled, from the current phi, which is relabelling the whole replay after every update.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from backend.learner.algorithms.base import DemoReading, MethodInfo
from backend.learner.algorithms.rounds import AsksPreferences
from backend.learner.config import Method
from backend.learner.ldre import LDRE
from backend.learner.replay import Transitions
from backend.learner.rewards import LDREReward

if TYPE_CHECKING:
    from backend.learner.trainer import Trainer


class AILP(AsksPreferences):
    info = MethodInfo(
        Method.AILP,
        "AILP",
        "Adversarial imitation learning with preferences: one reward from demonstrations and preferences.",
        sections=("ldre", "feedback"),
        demonstrations=DemoReading.ALWAYS,
        uses_preferences=True,
        entropy_pretraining=True,
    )

    def __init__(self, trainer: Trainer) -> None:
        super().__init__(trainer, trainer.cfg.ldre.max_preferences)
        env = trainer.env
        self.ldre = LDRE(env.obs_dim, env.act_dim, trainer.cfg.ldre, trainer.device)
        self._reward = LDREReward(self.ldre)

    def reward(self, batch: Transitions) -> torch.Tensor:
        return self._reward(batch)

    def on_step(self) -> None:
        t = self.t
        if t.env_steps % t.cfg.ldre.update_interval == 0:
            self.rounds.pull()
            for _ in range(t.cfg.ldre.updates_per_interval):
                self._ldre_update()

    def _ldre_update(self) -> None:
        t, c = self.t, self.t.cfg.ldre
        policy_batch = demo_batch = mix = None
        if len(t.demos) > 0:
            tr = t.replay.sample(c.batch_size, t.rng)
            policy_batch = (tr.obs, tr.actions)
            demo_batch = t.demos.sample(c.batch_size, t.rng)
            if c.gradient_penalty > 0:  # drawn only when on: a run without it keeps its stream
                mix = torch.as_tensor(t.rng.uniform(size=(c.batch_size, 1)), dtype=tr.obs.dtype, device=t.device)
        prefs = self.rounds.prefs.sample(c.pref_batch_size, t.rng) if self.info.uses_preferences else []
        t.averager.add(self.ldre.update(policy_batch, demo_batch, prefs, t.store, t.sac.actor, mix))

    def on_boundary(self) -> None:
        if self.info.uses_preferences and self.rounds.due():
            self.rounds.ask(self.scores, self.step_rewards)

    def scores(self, ids: Any) -> np.ndarray:
        return self.ldre.trajectory_scores(list(ids), self.t.store, self.t.sac.actor)

    def step_rewards(self, ids: Any) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """-phi(s, a) at each step of each trajectory: the reward SAC trains on."""
        return [(r, None) for r in self.ldre.step_rewards(list(ids), self.t.store)]

    def state_dict(self) -> dict[str, Any]:
        return {"ldre": self.ldre.state_dict(), **super().state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ldre.load_state_dict(state["ldre"])
        super().load_state_dict(state)


class AIRL(AILP):
    """AIRL+SAC as the paper ran it (footnote 2): AILP's estimator trained as a standard
    discriminator on demonstrations against replay samples, and no preferences (alpha = 0)."""

    info = MethodInfo(
        Method.AIRL,
        "AIRL+SAC",
        "Adversarial imitation from demonstrations only (AILP without preferences).",
        sections=("ldre",),
        demonstrations=DemoReading.ALWAYS,
        uses_preferences=False,
        entropy_pretraining=True,
    )
