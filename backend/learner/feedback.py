"""What the learner exchanges with a teacher, and the interface every teacher implements.

The learner proposes queries (pairs of its own trajectories) and pulls whatever labels and
demonstrations have arrived; it never blocks on a teacher. A simulated teacher answers at once;
a human behind the web service answers whenever they do.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from backend.learner.trajectory import Trajectory


class Label(enum.StrEnum):
    FIRST = "first"
    """The first trajectory is better."""
    SECOND = "second"
    """The second trajectory is better."""
    EQUAL = "equal"
    """Equally good: the loss pulls R(xi1) and R(xi2) together (see ``preferences.py``)."""
    SKIP = "skip"
    """The teacher cannot tell: recorded and counted, but never enters the loss."""


@dataclass(frozen=True)
class Query:
    query_id: int
    first: Trajectory
    second: Trajectory


@dataclass(frozen=True)
class Answer:
    query_id: int
    label: Label
    pair: tuple[Trajectory, Trajectory] | None = None
    """The two trajectories, when the query was asked by a learner state that was since lost
    (a worker killed after asking, resumed from an older checkpoint): the learner adopts them."""


@runtime_checkable
class FeedbackSource(Protocol):
    """A teacher as the learner sees it."""

    def submit_queries(self, queries: Sequence[Query]) -> None:
        """Ask for labels on these pairs. Must not block."""

    def collect_answers(self) -> list[Answer]:
        """Labels that arrived since the last call (possibly none)."""

    def collect_demonstrations(self) -> list[Trajectory]:
        """Demonstrations that arrived since the last call (possibly none)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume this source exactly (random state, pending work)."""

    def load_state_dict(self, state: dict[str, Any]) -> None: ...
