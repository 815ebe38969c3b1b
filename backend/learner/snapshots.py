"""The policy at its evaluations: the actor's weights at the latest evaluation and at the best
one (by success, then return), kept in the checkpoint so that a run whose success falls after a
peak still holds, and can export, the peak's policy.

Only the actor is kept (a few hundred kB), never the critics or the replay buffer.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import torch


class PolicyChoice(enum.StrEnum):
    """Which of a run's policies to take."""

    LATEST = "latest"
    """The actor at the run's latest evaluation (the one its latest evaluation clip shows);
    before any evaluation, the actor as the last checkpoint holds it."""
    BEST = "best"
    """The actor at the run's best evaluation: the highest success rate, then return."""


@dataclass(frozen=True)
class PolicySnapshot:
    env_steps: int
    learning_steps: int
    success: float
    mean_return: float
    actor: dict[str, torch.Tensor]
    """The actor's state dict (on the CPU, cloned)."""

    def beats(self, other: PolicySnapshot | None) -> bool:
        """Better than ``other``: a higher success rate, or as high and a higher return (a tie
        keeps the earlier one)."""
        if other is None:
            return True
        return (self.success, self.mean_return) > (other.success, other.mean_return)

    def to_state(self) -> dict[str, Any]:
        return {"env_steps": self.env_steps, "learning_steps": self.learning_steps, "success": self.success,
                "return": self.mean_return, "actor": self.actor}  # fmt: skip

    @classmethod
    def from_state(cls, s: dict[str, Any]) -> PolicySnapshot:
        return cls(int(s["env_steps"]), int(s["learning_steps"]), float(s["success"]), float(s["return"]), s["actor"])


class SnapshotKeeper:
    """The latest and the best evaluation's actor."""

    def __init__(self) -> None:
        self.latest: PolicySnapshot | None = None
        self.best: PolicySnapshot | None = None

    def offer(self, actor: torch.nn.Module, env_steps: int, learning_steps: int, success: float, ret: float) -> bool:
        """Records an evaluation of ``actor``; returns whether it is the best so far."""
        weights = {k: v.detach().to("cpu", copy=True) for k, v in actor.state_dict().items()}
        snap = PolicySnapshot(env_steps, learning_steps, float(success), float(ret), weights)
        self.latest = snap
        if snap.beats(self.best):
            self.best = snap
            return True
        return False

    def state_dict(self) -> dict[str, Any]:
        return {"latest": self.latest.to_state() if self.latest else None,
                "best": self.best.to_state() if self.best else None}  # fmt: skip

    def load_state_dict(self, s: dict[str, Any] | None) -> None:
        """``None``: a checkpoint from before snapshots were kept (nothing to restore)."""
        s = s or {}
        self.latest = PolicySnapshot.from_state(s["latest"]) if s.get("latest") else None
        self.best = PolicySnapshot.from_state(s["best"]) if s.get("best") else None
