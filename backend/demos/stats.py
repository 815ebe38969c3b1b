"""Measured returns of the expert and imperfect demonstrators per task (``stats.json``).

The expert mean return normalises evaluation returns (paper section 5). ``bench/demos.py``
measures and rewrites the file; a demonstration file's own metadata can supply the figure for
tasks without a scripted expert.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

STATS_PATH = Path(__file__).with_name("stats.json")


@cache
def load_stats() -> dict[str, Any]:
    if not STATS_PATH.is_file():
        return {}
    return dict(json.loads(STATS_PATH.read_text()))


def expert_mean_return(task: str) -> float | None:
    entry = load_stats().get(task, {}).get("expert")
    return float(entry["mean_return"]) if entry else None
