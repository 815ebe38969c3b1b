"""Study mode (``feedback.study_mode``): a run where people are measured, so its teachers see
no true return, reward or success of anything. This module is the one list of what that hides;
the routers that would show it ask here. Admins see everything, and an oracle (a simulated
teacher, the measuring instrument) still reads the true returns it answers by.
"""

from __future__ import annotations

from typing import Any

from backend.service.deps import Caller
from backend.service.run_progress import feedback_flag
from storage.models import Run

HIDDEN_PREFIXES = ("eval/",)
"""Metric series of the true task: success, return, normalised return, the best kept."""
HIDDEN_SERIES = frozenset({"train/episode_success", "feedback/gold_accuracy"})
"""Other series computed from the true reward: the training episodes' success, and how often
the teachers agreed with the oracle on gold queries."""
HIDDEN_EVENTS = frozenset({"evaluation"})
"""Events that carry the true task's figures (an evaluation's success and return)."""
HIDDEN_KEYS = frozenset({"last_success"})
"""Keys dropped from any other event's payload (progress reports the last evaluation's success)."""


def hides_truth(run: Run, caller: Caller) -> bool:
    """Whether this caller may not see the run's true figures."""
    return not caller.is_admin and not caller.is_oracle and feedback_flag(run, "study_mode")


def series_shown(name: str) -> bool:
    return not name.startswith(HIDDEN_PREFIXES) and name not in HIDDEN_SERIES


def event_shown(kind: str, payload: dict[str, Any]) -> dict[str, Any] | None:
    """The event as a study's teacher may see it; None to leave it out."""
    if kind in HIDDEN_EVENTS:
        return None
    return {k: v for k, v in payload.items() if k not in HIDDEN_KEYS}
