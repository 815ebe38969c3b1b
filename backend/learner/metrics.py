"""Metrics as JSON lines under stable names (``train/``, ``eval/``, ``feedback/``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Protocol


class MetricsSink(Protocol):
    """Somewhere else metrics go (the service's database)."""

    def write(self, record: dict[str, Any]) -> None: ...

    def truncate_after(self, env_steps: int) -> None: ...


class MetricsLog:
    def __init__(self, path: Path | None, sink: MetricsSink | None = None) -> None:
        self.path = path
        self.sink = sink
        self.last: dict[str, Any] = {}
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)

    def write(self, record: dict[str, Any]) -> None:
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in record.items()}
        self.last.update(clean)
        if self.sink is not None:
            self.sink.write(clean)
        if self.path is None:
            return
        with self.path.open("a") as f:
            f.write(json.dumps(clean) + "\n")

    def truncate_after(self, env_steps: int) -> None:
        """Drop records written after a checkpoint, so a resumed run does not log them twice."""
        if self.sink is not None:
            self.sink.truncate_after(env_steps)
        if self.path is None or not self.path.exists():
            return
        keep = [line for line in self.path.read_text().splitlines() if json.loads(line)["env_steps"] <= env_steps]
        self.path.write_text("".join(line + "\n" for line in keep))


def read_metrics(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


class Averager:
    """Running means of scalar metrics between two log lines."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, metrics: dict[str, float]) -> None:
        for k, v in metrics.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
            self.counts[k] = self.counts.get(k, 0) + 1

    def pop(self) -> dict[str, float]:
        out = {k: self.sums[k] / self.counts[k] for k in self.sums}
        self.sums, self.counts = {}, {}
        return out
