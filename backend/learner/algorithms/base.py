"""The face every learning method shows the training loop, and its registry entry.

The loop (``trainer.py``) is plain off-policy RL: it steps the environment, fills the replay,
updates SAC on whatever reward the method gives, evaluates and checkpoints. It knows no method
by name; everything a method adds (its reward model, what it does before the first step, at
each step, between episodes and at the end, and its state) comes through :class:`Algorithm`.
A method that is not off-policy RL by itself (behaviour cloning) plugs in at ``on_start``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import torch

from backend.learner.config import Method, PretrainConfig
from backend.learner.imported import ImportedFeedback
from backend.learner.replay import Transitions

if TYPE_CHECKING:
    from backend.learner.trainer import Trainer


class DemoReading(enum.StrEnum):
    """When a method reads demonstrations: what decides whether an upload or a tele-operated
    take can still help a run (the API refuses one that cannot, naming the method)."""

    NEVER = "never"
    """It learns from preferences or the true reward alone (PEBBLE, SAC)."""
    AT_START = "at-start"
    """Once, before its first step (behaviour cloning): what the run was created with, and what
    was uploaded before a worker first took it."""
    ALWAYS = "always"
    """At every reward update (the density-ratio estimator's demonstrations: AILP, AIRL)."""


def demonstration_refusal(info: MethodInfo, started: bool) -> str | None:
    """Why a demonstration given to a run of this method now would never be read; None if it will."""
    name = info.label
    if info.demonstrations is DemoReading.NEVER:
        return f"{name} does not learn from demonstrations; this run would never read it"
    if info.demonstrations is DemoReading.AT_START and started:
        return f"{name} reads demonstrations only before its first step, and this run has started"
    return None


@dataclass(frozen=True)
class MethodInfo:
    """What a user (CLI help, API, the UI's create form) and the loop need to know of a method."""

    method: Method
    label: str
    """Display name."""
    summary: str
    """One sentence for the UI and ``--help``."""
    sections: tuple[str, ...]
    """The RunConfig sections this method reads besides sac, eval and the common fields."""
    demonstrations: DemoReading
    """When it reads demonstrations (``cfg.demos`` at the start, uploads as they come)."""
    uses_preferences: bool
    entropy_pretraining: bool
    """Pre-trains on PEBBLE's state entropy after the random steps (and shares that cache)."""
    behaviour_cloning: bool = False
    """Clones the initial demonstrations into the actor before the first step (so it needs at
    least one), and that actor acts from the first step; otherwise the first
    ``pretrain.random_steps`` act uniformly at random. Either way SAC does not update during them."""
    reward_ensemble: bool = False
    """Learns an ensemble of reward networks (so disagreement query selection applies)."""

    @property
    def uses_demonstrations(self) -> bool:
        return self.demonstrations is not DemoReading.NEVER

    def pretrain_steps(self, p: PretrainConfig) -> int:
        """Environment steps of its pre-training: the random steps, then the state-entropy steps
        for a method that pre-trains on state entropy."""
        return p.random_steps + (p.entropy_steps if self.entropy_pretraining else 0)


class Algorithm:
    """A learning method; the defaults are those of SAC on a fixed reward."""

    info: ClassVar[MethodInfo]

    def __init__(self, trainer: Trainer) -> None:
        self.t = trainer

    @property
    def takes_feedback(self) -> bool:
        """Reads labels or demonstrations that arrive during the run."""
        return self.info.uses_preferences or self.info.demonstrations is DemoReading.ALWAYS

    def take_demonstrations(self) -> int:
        """The one path by which demonstrations that teachers gave reach the learner: they join
        what it trains on and are marked used. Returns how many arrived."""
        demos = self.t.feedback.collect_demonstrations()
        self.t.demos.add(demos)
        return len(demos)

    def take_import(self, imported: ImportedFeedback) -> dict[str, float]:
        """Adopt a dataset's teaching data before the first step; returns the counts it took
        (``feedback/imported_*``). The demonstrations join what a method that reads them trains on;
        a method that asks takes the answers too (``AsksPreferences``)."""
        demos = list(imported.demonstrations) if self.info.uses_demonstrations else []
        self.t.demos.add(demos)
        return {"feedback/imported_demonstrations": float(len(demos))}

    def reward(self, batch: Transitions) -> torch.Tensor:
        """(B,) rewards of sampled transitions after pre-training."""
        raise NotImplementedError

    def on_start(self) -> None:
        """Once, before the first environment step of a new run (behaviour cloning, D-REX)."""

    def on_learning_start(self) -> None:
        """Once, when pre-training ends."""

    def on_step(self) -> None:
        """After each environment step of the learning phase."""

    def on_boundary(self) -> None:
        """Between episodes of the learning phase (query rounds)."""

    def on_finish(self) -> None:
        """Before the final or an interrupting checkpoint: take the feedback that has arrived."""

    def labels(self) -> int:
        """Labels received from teachers (for progress reports)."""
        return 0

    def pending(self) -> int:
        """Queries asked and not answered yet."""
        return 0

    def metrics(self) -> dict[str, float]:
        """Added to every ``train/`` log record (counts of ``feedback/``)."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
