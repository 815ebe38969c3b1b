"""Preference data and the preference loss of AILP (eq. 9) with its ablations.

Scale: R(xi) = sum_t [log pi_k(a_t|s_t) - phi(s_t, a_t)] sums 250 terms, and log pi of a
tanh-Gaussian can be large, so sums differ by hundreds and a fixed margin or temperature
would mean something different on every task length. We therefore use the per-step *mean*
R(xi) / T in the loss, in query selection and in P(xi1 > xi2); the ordering of trajectories
of equal length is unchanged. The hinge margin ``m`` (default 0.1) is on that scale.

The loss reads comparisons (``expansion.py``), whatever the teacher answered:
- target 1 or 0: hinge max(0, m - (R_better - R_worse)); sigmoid: -log sigmoid(R_better - R_worse).
- target 1/2 (equal, tied): hinge max(0, |R1 - R2| - m) (zero while the two are within the
  margin, pulling them together beyond it); sigmoid: cross-entropy with target 1/2, as in B-Pref.
- can't tell makes no comparison: counted in ``feedback/skip``, and takes no window slot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from backend.learner.config import PrefLoss
from backend.learner.expansion import Comparison, expand
from backend.learner.feedback import (
    CantTell,
    Choice,
    PreferenceResponse,
    RatingResponse,
    Response,
    response_from_json,
    response_to_json,
)


@dataclass(frozen=True)
class TakenAnswer:
    """A response the learner has taken, with the trajectory ids of its query."""

    query_id: int
    ids: tuple[int, ...]
    response: Response
    round: int = -1
    """The query round it answers; -1 (unknown: an adopted answer) is compared with no other."""


def preference_loss(
    r1: torch.Tensor, r2: torch.Tensor, targets: Sequence[float], kind: PrefLoss, margin: float
) -> torch.Tensor:
    """Mean loss over comparisons, given the per-step mean returns R(xi1)/T and R(xi2)/T and
    each comparison's target P(xi1 better)."""
    target = torch.tensor(list(targets), dtype=r1.dtype, device=r1.device)
    diff = r1 - r2
    if kind is PrefLoss.SIGMOID:
        return F.binary_cross_entropy_with_logits(diff, target)
    # Signed difference "preferred minus other" for strict labels; |diff| for equal.
    strict = target != 0.5
    signed = torch.where(target == 1.0, diff, -diff)
    per_pair = torch.where(strict, F.relu(margin - signed), F.relu(diff.abs() - margin))
    return per_pair.mean()


_LEGACY_LABELS: dict[str, Response] = {
    "first": PreferenceResponse(Choice.FIRST),
    "second": PreferenceResponse(Choice.SECOND),
    "equal": PreferenceResponse(Choice.EQUAL),
    "skip": CantTell(),
}
"""The labels of checkpoints written before responses were typed."""


class PreferenceBuffer:
    """Every response taken (for counting and checkpoints), the comparisons they expanded to,
    and the window the losses read: the comparisons of the most recent ``max_preferences``
    answers that made any (the paper's 300 most recent preferences, where an answer to a pair
    is one). A window of comparisons instead would keep only the last 50 rankings of 4 clips,
    or a few ratings, at the budget where it keeps 300 pairs."""

    def __init__(self, max_preferences: int) -> None:
        self.max_preferences = max_preferences
        self.answers: list[TakenAnswer] = []
        self.comparisons: list[Comparison] = []
        self._made: list[int] = []
        """How many comparisons each answer that made any expanded to, in order."""
        self._rated: dict[int, list[tuple[int, int]]] = {}
        """Per round, (trajectory id, score) of every clip rated so far."""

    def add(self, answer: TakenAnswer) -> list[Comparison]:
        """Take one response; returns the comparisons it made."""
        rated = self._rated.setdefault(answer.round, []) if answer.round >= 0 else []
        made = expand(answer.response, answer.ids, rated)
        if isinstance(answer.response, RatingResponse) and answer.round >= 0:
            rated.extend(zip(answer.ids, answer.response.scores, strict=True))
        self.answers.append(answer)
        self.comparisons.extend(made)
        if made:
            self._made.append(len(made))
        return made

    def window(self) -> list[Comparison]:
        n = sum(self._made[-self.max_preferences :])
        return self.comparisons[len(self.comparisons) - n :]

    def sample(self, n: int, rng: np.random.Generator) -> list[Comparison]:
        win = self.window()
        if not win:
            return []
        if len(win) <= n:
            return win
        idx = rng.choice(len(win), size=n, replace=False)
        return [win[i] for i in sorted(idx.tolist())]

    def counts(self) -> dict[str, int]:
        """``feedback/answers`` (= ``feedback/labels``, the older name) counts responses,
        ``feedback/skip`` those that could not tell; ``feedback/first``, ``second`` and ``equal``
        count comparisons by target (for pairs: the labels, as before responses were typed)."""
        skips = sum(isinstance(a.response, CantTell) for a in self.answers)
        by_target = {1.0: 0, 0.0: 0, 0.5: 0}
        for c in self.comparisons:
            by_target[c.target] += 1
        return {
            "feedback/answers": len(self.answers),
            "feedback/comparisons": len(self.comparisons),
            "feedback/first": by_target[1.0],
            "feedback/second": by_target[0.0],
            "feedback/equal": by_target[0.5],
            "feedback/skip": skips,
            "feedback/labels": len(self.answers),
            "feedback/in_window": len(self.window()),
        }

    def state_dict(self) -> dict[str, Any]:
        # Comparisons are not stored: they are re-expanded, in the same order, on load.
        return {"answers": [(a.query_id, list(a.ids), response_to_json(a.response), a.round) for a in self.answers]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.answers, self.comparisons, self._rated, self._made = [], [], {}, []
        if "all" in state:  # a checkpoint of labelled pairs
            for a, b, label, qid in state["all"]:
                self.add(TakenAnswer(int(qid), (int(a), int(b)), _LEGACY_LABELS[label]))
            return
        for qid, ids, response, rnd in state["answers"]:
            self.add(TakenAnswer(int(qid), tuple(int(i) for i in ids), response_from_json(response), int(rnd)))
