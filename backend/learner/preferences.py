"""Preference data and the preference loss of AILP (eq. 9) with its ablations.

Scale: R(xi) = sum_t [log pi_k(a_t|s_t) - phi(s_t, a_t)] sums 250 terms, and log pi of a
tanh-Gaussian can be large, so sums differ by hundreds and a fixed margin or temperature
would mean something different on every task length. We therefore use the per-step *mean*
R(xi) / T in the loss, in query selection and in P(xi1 > xi2); the ordering of trajectories
of equal length is unchanged. The hinge margin ``m`` (default 0.1) is on that scale.

Labels:
- FIRST / SECOND: hinge max(0, m - (R_pref - R_other)); sigmoid: -log sigmoid(R_pref - R_other).
- EQUAL: hinge max(0, |R1 - R2| - m) (zero while the two are within the margin, pulling them
  together beyond it); sigmoid: cross-entropy with target 1/2, as in B-Pref.
- SKIP: stored, counted in ``feedback/skipped``, never in the loss, and does not take one of
  the ``max_preferences`` slots.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from backend.learner.config import PrefLoss
from backend.learner.feedback import Label


@dataclass(frozen=True)
class Preference:
    first: int
    """Trajectory id of the first trajectory."""
    second: int
    label: Label
    query_id: int


def preference_loss(
    r1: torch.Tensor, r2: torch.Tensor, labels: list[Label], kind: PrefLoss, margin: float
) -> torch.Tensor:
    """Mean loss over pairs, given the per-step mean returns R(xi1)/T and R(xi2)/T."""
    if any(lab is Label.SKIP for lab in labels):
        raise ValueError("skipped preferences never enter the loss")
    target = torch.tensor(
        [1.0 if lab is Label.FIRST else 0.0 if lab is Label.SECOND else 0.5 for lab in labels],
        device=r1.device,
    )
    diff = r1 - r2
    if kind is PrefLoss.SIGMOID:
        return F.binary_cross_entropy_with_logits(diff, target)
    # Signed difference "preferred minus other" for strict labels; |diff| for equal.
    strict = target != 0.5
    signed = torch.where(target == 1.0, diff, -diff)
    per_pair = torch.where(strict, F.relu(margin - signed), F.relu(diff.abs() - margin))
    return per_pair.mean()


class PreferenceBuffer:
    """All labels ever received (for counting and checkpoints) and the recent usable window."""

    def __init__(self, max_preferences: int) -> None:
        self.max_preferences = max_preferences
        self.all: list[Preference] = []

    def add(self, pref: Preference) -> None:
        self.all.append(pref)

    def window(self) -> list[Preference]:
        usable = [p for p in self.all if p.label is not Label.SKIP]
        return usable[-self.max_preferences :]

    def sample(self, n: int, rng: np.random.Generator) -> list[Preference]:
        win = self.window()
        if not win:
            return []
        if len(win) <= n:
            return win
        idx = rng.choice(len(win), size=n, replace=False)
        return [win[i] for i in sorted(idx.tolist())]

    def counts(self) -> dict[str, int]:
        out = {f"feedback/{lab.value}": 0 for lab in Label}
        for p in self.all:
            out[f"feedback/{p.label.value}"] += 1
        out["feedback/labels"] = len(self.all)
        out["feedback/in_window"] = len(self.window())
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"all": [(p.first, p.second, p.label.value, p.query_id) for p in self.all]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.all = [Preference(a, b, Label(lab), q) for a, b, lab, q in state["all"]]
