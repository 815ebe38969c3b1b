"""Benchmarks that keep a history: each run appends one entry to a JSON list under bench/results/."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def append_entry(path: Path, entry: dict[str, Any]) -> None:
    """Append ``entry`` to the JSON list in ``path`` (a new list if there is none yet)."""
    entries = json.loads(path.read_text()) if path.exists() else []
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([*entries, entry], indent=1) + "\n")


def spread(samples: list[float]) -> dict[str, float]:
    """A timed cell's repeats as its median and range."""
    return {"median": float(np.median(samples)), "min": min(samples), "max": max(samples)}
