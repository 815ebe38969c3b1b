"""bench/op_time.py: the operator clock over real SAC updates."""

from collections.abc import Callable
from types import ModuleType

import pytest
import torch

from backend.learner.config import Precision


def test_the_clock_splits_an_update_into_products_by_shape_and_other_operators(
    bench_module: Callable[[str], ModuleType],
) -> None:
    ot = bench_module("op_time")
    threads = torch.get_num_threads()
    try:
        r = ot.time_operators(threads=1, updates=2, warmup=1, precision=Precision.FLOAT32)
    finally:
        torch.set_num_threads(threads)
    ops = r["operators"]
    # The critics' hidden layers: 512 x 256 activations by 256 x 256 weights, forward and backward.
    assert ops["addmm 1x256 @ 512x256 @ 256x256"]["calls"] > 0
    assert any(k.startswith("mm ") and k.endswith("T") for k in ops)  # a backward's transposed operand
    assert ops["threshold_backward"]["calls"] > 0  # ReLU's backward is not a product
    assert 0 < r["products_ms_per_update"] < r["operators_ms_per_update"]
    assert r["operators_ms_per_update"] == pytest.approx(sum(op["ms"] for op in ops.values()))
    assert r["plain_ms_per_update"] > 0
