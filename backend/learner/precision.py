"""Which float type the hidden-layer matrix products of the SAC networks and of PEBBLE's reward use.

bfloat16 products run 3-4x faster than float32 on CPUs with native bfloat16 dot products
(AVX512-BF16 or AMX) and on recent GPUs; elsewhere they are emulated and slower, so ``auto``
takes them only where the hardware has them. ``bench/learning_comparison.py`` compares the
learning curves of both.
"""

from __future__ import annotations

import logging

import torch

from backend.learner.config import Precision

log = logging.getLogger(__name__)


def native_bfloat16(device: torch.device) -> bool:
    """True where bfloat16 matrix products run in hardware on ``device``."""
    if device.type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported(including_emulation=False))
    if device.type == "cpu":
        # Private probes of torch's CPU feature detection; absent ones mean "not known to be native".
        probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
        return any(bool(getattr(torch.cpu, p, lambda: False)()) for p in probes)
    return False


def compute_dtype(precision: Precision, device: torch.device, field: str = "sac.precision") -> torch.dtype:
    """The dtype of hidden-layer matrix products for ``precision`` on ``device`` (``field``: the
    setting it came from, named in the warning)."""
    if precision is Precision.BFLOAT16:
        if not native_bfloat16(device):
            # Emulated products: a batched critic product took 113 ms against 1.7 ms in float32
            # on an AVX2-only CPU (bench/profile_step.py). Asked for, so kept, but said.
            log.warning(
                "%s=bfloat16 on %s, which has no native bfloat16 products: they are emulated, "
                "many times slower than float32 ('auto' would take float32 here)",
                field,
                device,
            )
        return torch.bfloat16
    if precision is Precision.AUTO and native_bfloat16(device):
        return torch.bfloat16
    return torch.float32


def dtype_name(dtype: torch.dtype) -> str:
    """``torch.bfloat16`` -> ``"bfloat16"`` (for logs and cache keys)."""
    return str(dtype).removeprefix("torch.")
