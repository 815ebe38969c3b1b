"""PEBBLE (Lee et al. 2021) on the paper's schedule, and its BC- and D-REX-initialised variants.

- The reward is an ensemble (``reward_ensemble.py``) trained only when new labels arrived
  (looked for every ``pebble.poll_interval`` steps), over all recent labels.
- Relabelling: SAC's rewards are those of the current ensemble, computed when a transition is
  first sampled after a reward update and kept until the next (``rewards.CachedReward``). The
  ensemble changes only at a reward update, so this *is* relabelling the whole replay after
  each update, without its cost (``tests/learner/algorithms/test_pebble.py`` checks it).
- Queries: the run's selector (disagreement or entropy) on each member's returns; the first
  round, before the reward was ever trained, is uniform (B-Pref).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from backend.learner.algorithms.base import DemoReading, MethodInfo
from backend.learner.algorithms.bc import behaviour_clone
from backend.learner.algorithms.drex import noisy_rollouts, rank_by_noise
from backend.learner.algorithms.reward_ensemble import RewardEnsemble
from backend.learner.algorithms.rounds import AsksPreferences
from backend.learner.config import Method
from backend.learner.expansion import Comparison
from backend.learner.replay import Transitions
from backend.learner.rewards import CachedReward

if TYPE_CHECKING:
    from backend.learner.trainer import Trainer


class PEBBLE(AsksPreferences):
    info = MethodInfo(
        Method.PEBBLE,
        "PEBBLE",
        "Preference-based RL: a reward ensemble learned from preferences alone, after state-entropy pre-training.",
        sections=("pebble", "feedback"),
        demonstrations=DemoReading.NEVER,
        uses_preferences=True,
        entropy_pretraining=True,
        reward_ensemble=True,
    )

    def __init__(self, trainer: Trainer) -> None:
        super().__init__(trainer, trainer.cfg.pebble.max_preferences)
        env = trainer.env
        seed = int(np.random.SeedSequence([trainer.cfg.seed, 2]).generate_state(1)[0])
        self.ensemble = RewardEnsemble(env.obs_dim, env.act_dim, trainer.cfg.pebble, trainer.device, seed)
        self._reward = CachedReward(self.ensemble.reward, lambda: self.ensemble.updates, trainer.replay)
        self.automatic: list[Comparison] = []
        """Preferences the method made itself (D-REX); never counted as a teacher's."""

    def reward(self, batch: Transitions) -> torch.Tensor:
        return self._reward(batch)

    def on_step(self) -> None:
        if self.t.env_steps % self.t.cfg.pebble.poll_interval == 0:
            self.on_finish()

    def train_reward(self) -> None:
        t = self.t
        prefs = [*self.automatic, *self.rounds.prefs.window()][-t.cfg.pebble.max_preferences :]
        metrics = self.ensemble.train(prefs, t.store, t.rng)
        if metrics:
            t.log.write({**t.base_record(), **metrics})

    def on_boundary(self) -> None:
        if self.rounds.due():
            self.rounds.ask(self.scores, self.step_rewards, uniform=self.ensemble.updates == 0)

    def scores(self, ids: Any) -> np.ndarray:
        return self.ensemble.returns(list(ids), self.t.store)

    def step_rewards(self, ids: Any) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """The ensemble's mean reward at each step of each trajectory, and the members' spread."""
        return self.ensemble.step_rewards(list(ids), self.t.store)

    def on_finish(self) -> None:
        """Take what has arrived; new labels train the reward (the only time it is trained)."""
        self.rounds.pull()
        if self.rounds.take_fresh():
            self.train_reward()

    def metrics(self) -> dict[str, float]:
        return {**super().metrics(), "feedback/automatic_preferences": float(len(self.automatic))}

    def state_dict(self) -> dict[str, Any]:
        auto = [(p.first, p.second, p.target) for p in self.automatic]
        return {
            "reward_ensemble": self.ensemble.state_dict(),
            "reward_cache": self._reward.state_dict(),
            "automatic": auto,
            **super().state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ensemble.load_state_dict(state["reward_ensemble"])
        if "reward_cache" in state:  # else (older checkpoints) every reward is computed afresh
            self._reward.load_state_dict(state["reward_cache"])
        # Checkpoints before responses were typed hold the label "first" or "second".
        legacy = {"first": 1.0, "second": 0.0}
        self.automatic = [
            Comparison(int(a), int(b), legacy[t] if isinstance(t, str) else float(t)) for a, b, t in state["automatic"]
        ]
        super().load_state_dict(state)


class BCPebble(PEBBLE):
    """BC+PEBBLE: behaviour cloning of the demonstrations initialises the actor, which acts from
    the first step; no state-entropy pre-training."""

    info = MethodInfo(
        Method.BC_PEBBLE,
        "BC+PEBBLE",
        "PEBBLE whose policy starts as a behaviour clone of the demonstrations.",
        sections=("pebble", "bc", "feedback"),
        demonstrations=DemoReading.AT_START,
        uses_preferences=True,
        entropy_pretraining=False,
        behaviour_cloning=True,
        reward_ensemble=True,
    )

    def on_start(self) -> None:
        t = self.t
        self.take_demonstrations()  # uploaded before the run's first step: cloned with the rest
        losses = behaviour_clone(t.sac.actor, t.demos, t.cfg.bc, t.rng)
        if losses:
            t.log.write({**t.base_record(), "pretrain/bc_loss_first": losses[0], "pretrain/bc_loss": losses[-1]})


class DrexPebble(BCPebble):
    """D-REX+PEBBLE: the behaviour clone is rolled out at several noise levels; less noise is
    preferred, and those automatic preferences train the reward before PEBBLE goes on. The
    rollouts join the trajectory store, not the replay; their environment steps are logged as
    ``pretrain/drex_env_steps`` and counted in neither ``env_steps`` nor the learning budget."""

    info = MethodInfo(
        Method.DREX_PEBBLE,
        "D-REX+PEBBLE",
        "PEBBLE whose reward starts from preferences ranked by noise injected into a behaviour clone.",
        sections=("pebble", "bc", "drex", "feedback"),
        demonstrations=DemoReading.AT_START,
        uses_preferences=True,
        entropy_pretraining=False,
        behaviour_cloning=True,
        reward_ensemble=True,
    )

    def on_start(self) -> None:
        super().on_start()
        t, c = self.t, self.t.cfg.drex
        actor = t.sac.actor

        def bc_policy(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                o = torch.as_tensor(obs, dtype=torch.float32, device=t.device).unsqueeze(0)
                return actor.mean_action(o).squeeze(0).cpu().numpy().astype(np.float64)

        rollouts = noisy_rollouts(t.env, bc_policy, c.noise_levels, c.rollouts_per_level, t.rng)
        levelled = [(eps, t.store.add(traj)) for eps, traj in rollouts]
        self.automatic = rank_by_noise(levelled)
        t.log.write({**t.base_record(), "pretrain/drex_env_steps": float(sum(len(tr) for _, tr in rollouts))})
        self.train_reward()
