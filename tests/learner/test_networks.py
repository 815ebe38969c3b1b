"""The networks' own arithmetic: the twin critic's output layer and its hand-written backward."""

from __future__ import annotations

import torch

from backend.learner.networks import _BatchedOutput


def _layer(seed: int, dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    bias = torch.randn(2, 1, 1, generator=g, dtype=dtype)
    x = torch.randn(2, 512, 256, generator=g, dtype=dtype).relu()
    weight = torch.randn(2, 256, 1, generator=g, dtype=dtype) * 0.06
    return bias.requires_grad_(), x.requires_grad_(), weight.requires_grad_()


def test_output_layer_gradients_are_those_of_the_batched_product() -> None:
    # Bitwise, not close: a float32 run is held to the batched critic's numbers.
    for seed in range(10):
        inputs = _layer(seed)
        upstream = torch.randn(2, 512, 1, generator=torch.Generator().manual_seed(100 + seed)) * 1e-3
        new_out = _BatchedOutput.apply(*inputs)
        old_out = torch.baddbmm(*inputs)
        assert torch.equal(new_out, old_out)
        new = torch.autograd.grad(new_out, inputs, upstream)
        old = torch.autograd.grad(old_out, inputs, upstream)
        for name, a, b in zip(("bias", "x", "weight"), new, old, strict=True):
            assert torch.equal(a, b), f"{name} gradient differs (seed {seed})"


def test_output_layer_backward_is_the_derivative() -> None:
    small = [t.detach()[:, :5, :3].clone().double().requires_grad_() for t in _layer(0)]
    small[2] = torch.randn(2, 3, 1, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(_BatchedOutput.apply, tuple(small))


def test_output_layer_computes_only_the_gradients_asked_for() -> None:
    bias, x, weight = _layer(1)
    weight.requires_grad_(False)
    bias.requires_grad_(False)
    out = _BatchedOutput.apply(bias, x, weight)
    out.sum().backward()
    assert x.grad is not None and bias.grad is None and weight.grad is None
    # d(sum)/dx is each member's weight column, broadcast over the batch.
    assert torch.equal(x.grad, weight.transpose(1, 2).expand_as(x))
