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
