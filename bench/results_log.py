"""Benchmarks that keep a history: each run appends one entry to a JSON list under bench/results/."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from machine import cpu_flags


def append_entry(path: Path, entry: dict[str, Any]) -> None:
    """Append ``entry`` to the JSON list in ``path`` (a new list if there is none yet)."""
    entries = json.loads(path.read_text()) if path.exists() else []
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([*entries, entry], indent=1) + "\n")


def spread(samples: list[float]) -> dict[str, float]:
    """A timed cell's repeats as its median and range."""
    return {"median": float(np.median(samples)), "min": min(samples), "max": max(samples)}


def machine_stamp() -> dict[str, Any]:
    """What an entry is compared by: the CPU's flags, torch's version, and when (UTC) it ran."""
    return {
        "cpu_flags": cpu_flags(),
        "torch": torch.__version__,
        "when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
