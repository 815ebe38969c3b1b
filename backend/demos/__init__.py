"""Demonstrations: scripted experts, degraded (imperfect) experts, files and expert statistics."""

from backend.demos.experts import DEGRADATION, DegradedExpert, DemoError, demonstrator, generate_demos
from backend.demos.stats import expert_mean_return, load_stats

__all__ = [
    "DEGRADATION",
    "DegradedExpert",
    "DemoError",
    "demonstrator",
    "expert_mean_return",
    "generate_demos",
    "load_stats",
]
