"""bench/throughput_limit.py's product log: what it records of a loop's matrix products, and the
operands it replays them on."""

import time
from collections.abc import Callable
from types import ModuleType

import pytest
import torch


def test_the_log_counts_each_product_by_operator_layout_and_dtype(bench_module: Callable[[str], ModuleType]) -> None:
    tl = bench_module("throughput_limit")
    layer = torch.nn.Linear(43, 256)
    x = torch.randn(512, 43)
    log = tl.ProductLog()
    with log:
        layer(x).sum().backward()
        layer(x).sum().backward()
        x.bfloat16() @ layer.weight.t().bfloat16()
    aten = torch.ops.aten
    by_op: dict[object, int] = {}
    for (func, _, _), n in log.calls.items():
        by_op[func] = by_op.get(func, 0) + n
    # Each pass: the forward addmm, and the weight's gradient as a product of a transposed
    # operand (the input needs none); then one bfloat16 product of its own.
    assert by_op == {aten.addmm.default: 2, aten.mm.default: 3}
    specs = {call[1]: n for call, n in log.calls.items() if call[0] is aten.mm.default}
    dtypes = {tuple(s[2] for s in spec if isinstance(s, tuple)) for spec in specs}
    assert dtypes == {(torch.float32, torch.float32), (torch.bfloat16, torch.bfloat16)}
    assert sorted(specs.values()) == [1, 2]
    assert all(isinstance(func, torch._ops.OpOverload) for func, _, _ in log.calls)


def test_replayed_operands_keep_the_logged_shape_strides_and_dtype(bench_module: Callable[[str], ModuleType]) -> None:
    tl = bench_module("throughput_limit")
    a = torch.randn(256, 512).t()  # (512, 256), strides (1, 512): a transposed operand
    spec = tl._spec(a)
    replayed = tl._operand(spec)
    assert (tuple(replayed.shape), replayed.stride(), replayed.dtype) == ((512, 256), (1, 512), torch.float32)
    assert tl._operand(0.5) == 0.5  # scalars (alpha, beta) pass through
    log = tl.ProductLog()
    with log:
        torch.mm(a, torch.randn(256, 8))
    ((call, n),) = log.calls.items()
    assert n == 1 and tl.call_seconds(call, reps=2, bursts=1) > 0
    assert tl.products_seconds(log.calls) > 0


def test_the_log_times_the_products_as_they_ran_and_nothing_else(bench_module: Callable[[str], ModuleType]) -> None:
    tl = bench_module("throughput_limit")
    a, b = torch.randn(512, 256), torch.randn(256, 256)
    log = tl.ProductLog()
    t0 = time.perf_counter()
    with log:
        for _ in range(5):
            a @ b
    wall = time.perf_counter() - t0
    assert 0 < log.seconds <= wall
    timed = log.seconds
    with log:
        for _ in range(200):
            a.relu()  # not a product: no time counted
    assert log.seconds == timed
    assert tl.products_limit(0.010, 0.001) == pytest.approx(1 / 0.011)


def test_the_window_counts_one_episode_and_times_the_products_of_the_next(
    bench_module: Callable[[str], ModuleType],
) -> None:
    tl = bench_module("throughput_limit")
    from backend.learner.trainer import Progress

    layer = torch.nn.Linear(43, 256)
    x = torch.randn(512, 43)

    def boundary(env_steps: int, learning_steps: int, phase: str = "learning") -> Progress:
        return Progress(env_steps, learning_steps, 0.0, None, 0, 0, phase)

    def episode(passes: int) -> None:
        for _ in range(passes):
            layer(x).sum().backward()

    window = tl.FlopWindow(start=100)
    assert window(boundary(50, 0, "pretraining")) and window(boundary(90, 40))  # before the start
    assert window(boundary(150, 100))  # the counted episode begins
    episode(2)
    assert window(boundary(200, 150))  # ... and the timed one
    episode(4)
    assert window(boundary(300, 250)) is False  # two episodes: stop
    assert window.steps == 50 and window.timed_steps == 100
    # The counted episode: a forward and the weight's gradient per pass, 2 x 512 x 43 x 256 FLOPs each.
    assert window.flops_per_step == 2 * 2 * (2 * 512 * 43 * 256) / 50
    assert sum(window.products.calls.values()) == 4
    assert window.timed is not None and sum(window.timed.calls.values()) == 8 and window.timed.seconds > 0
