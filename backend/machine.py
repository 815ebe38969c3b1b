"""What a benchmark or a grid cell records about the machine it ran on: figures are comparable
only between machines with the same CPU features (SAC's speed triples with native bfloat16)."""

from __future__ import annotations

import os
import platform
from pathlib import Path

_FLAGS = {"avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"}


def _cpuinfo_field(name: str) -> str | None:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return None
    return next((ln.split(":", 1)[1].strip() for ln in lines if ln.split(":")[0].strip() == name), None)


def cpu_flags() -> list[str]:
    """The CPU features that decide SAC's speed here (bfloat16 and AVX-512 support)."""
    flags = _cpuinfo_field("flags")
    return sorted(f for f in flags.split() if f in _FLAGS) if flags else []


def machine_info() -> dict[str, object]:
    """The CPU model, its speed-relevant flags, the cores and the host."""
    return {
        "cpu": _cpuinfo_field("model name") or platform.processor() or "unknown",
        "cpu_flags": cpu_flags(),
        "cores": os.cpu_count(),
        "host": platform.node(),
    }


IDLE_BELOW_CORES = 0.3
"""Other processes using fewer cores than this: the machine is idle, a worker may use two."""
BUSY_ABOVE_CORES = 0.7
"""Other processes using more than this: one thread (between the two: keep the last choice)."""
AUTO_MAX_THREADS = 2
"""What ``bench/worker_threads.py`` measured (AMD EPYC, AVX2 only, 2 cores; medians of 3): idle,
2 threads train at 42.0 env steps/s and 1 at 26.7 (1.57x); beside two busy processes 1 thread
trains at 17.6 and 2 at 9.6 (1.84x the other way: the intra-op threads wait on each other).
More than two were never measured to help SAC at these sizes."""


class OtherLoad:
    """The cores that processes other than this one keep busy, from ``/proc/stat`` and this
    process's own CPU time between two samples (its child processes count as others)."""

    def __init__(self) -> None:
        self._last = self._sample()

    @staticmethod
    def _sample() -> tuple[float, float, float] | None:
        try:
            fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
        except OSError:
            return None
        ticks = [float(x) for x in fields]
        hz = float(os.sysconf("SC_CLK_TCK"))
        busy = (sum(ticks[:3]) + sum(ticks[5:8])) / hz  # user nice system, irq softirq steal
        own = os.times()
        return busy, own.user + own.system, own.elapsed

    def cores_busy(self) -> float | None:
        """Cores used by others since the last call (None where /proc/stat cannot be read)."""
        now, last = self._sample(), self._last
        self._last = now
        if now is None or last is None or now[2] <= last[2]:
            return None
        return max(0.0, ((now[0] - last[0]) - (now[1] - last[1])) / (now[2] - last[2]))


def choose_threads(others: float | None, current: int, cores: int | None = None) -> int:
    """Torch threads for a worker beside ``others`` busy cores: two (at most the cores) on an
    idle machine, one beside other work, the current choice in between (no flapping)."""
    most = max(1, min(AUTO_MAX_THREADS, cores or os.cpu_count() or 1))
    if others is None:
        return current
    if others < IDLE_BELOW_CORES:
        return most
    if others > BUSY_ABOVE_CORES:
        return 1
    return min(current, most)
