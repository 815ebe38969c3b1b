"""What a benchmark records about the machine it ran on."""

from __future__ import annotations

from pathlib import Path


def cpu_flags() -> list[str]:
    """The CPU features that decide SAC's speed here (bfloat16 and AVX-512 support)."""
    try:
        flags = next(ln for ln in Path("/proc/cpuinfo").read_text().splitlines() if ln.startswith("flags")).split()
    except (OSError, StopIteration):
        return []
    return sorted(f for f in flags if f in {"avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"})
