"""Neural networks of the learner: MLPs, a batched twin critic, a tanh-Gaussian actor.

The SAC networks take a ``compute_dtype`` for the products *between* hidden layers (256x256:
nearly all of the FLOPs; bfloat16 runs them 3-4x faster on CPUs with native bfloat16 dot
products). The input layer and the output layer always run in float32, and weights stay
float32: raw observations rounded to bfloat16's 3 significant digits would blur positions by
~4 mm at 0.7 m (enough to miss a button), and a Q of 500 would be off by up to 2, the size of
a step's reward.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class EnsembleLinear(nn.Module):
    """The weights of E independent linear layers, stacked: weight (E, in, out), bias (E, 1, out).

    Stacked so that a checkpoint holds one tensor per layer whatever E is; ``TwinCritic``
    evaluates its hidden layers member by member (why: its docstring)."""

    def __init__(self, ensemble: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(ensemble, in_dim, out_dim))
        self.bias = nn.Parameter(torch.empty(ensemble, 1, out_dim))
        bound = 1.0 / math.sqrt(in_dim)
        # The same init as nn.Linear, per member.
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def members(self, dtype: torch.dtype) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each member's (weight (in, out), bias (1, out)), cast to ``dtype`` (autograd casts their
        gradients back). One ``unbind`` per tensor: its backward stacks the members' gradients,
        where indexing each member would fill a zero gradient per member and add them."""
        return list(zip(self.weight.to(dtype).unbind(0), self.bias.to(dtype).unbind(0), strict=True))


class _BatchedOutput(torch.autograd.Function):
    """``baddbmm(bias, x, weight)`` for an output layer of one column: the forward is the batched
    product (its value fixes a float32 run, see ``TwinCritic``), the backward is computed member by
    member. Autograd's own backward of that product is two more batched products with a single
    row or column, the slowest kernels of an update on CPU (0.2-2 ms each for 2 x 512 x 256 MACs in a
    profile by input shape; issue 24). Its gradients are the same numbers: the input's gradient is an
    outer product, one rounding per element whichever way it is formed; the weight's is a
    per-member 2-D product, which MKL sums in the batched product's order, and the bias's is the
    same reduction autograd uses (``test_sac.py`` holds a whole run to that, bitwise).

    The forward is torch's naive batched kernel for one output column (about 0.35 ms a call on
    an AVX2 core): its sum is ``acc = b; for k: acc = acc + x[:, k] * w[k]``, one rounding per
    step, unfused. No ``mul``/``sum``/``mv``/``addmm`` form gives those bits, so it stays, for
    float32 runs that equal the batched critic's (about 2 % of an update; issue 24)."""

    @staticmethod
    def forward(ctx: Any, bias: torch.Tensor, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, weight)
        return torch.baddbmm(bias, x, weight)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        x, weight = ctx.saved_tensors
        need_bias, need_x, need_weight = ctx.needs_input_grad
        grad_bias = grad.sum(1, keepdim=True) if need_bias else None
        grad_x = grad * weight.transpose(1, 2) if need_x else None
        grad_weight = torch.stack([xe.t().mm(ge) for xe, ge in zip(x, grad, strict=True)]) if need_weight else None
        return grad_bias, grad_x, grad_weight


class TwinCritic(nn.Module):
    """Both Q networks of SAC: the hidden layers member by member (one 2-D product per layer and
    member), the output layer as one batched product over both members.

    A batched product per hidden layer (``baddbmm`` over the stacked weights) did the same FLOPs
    slower on CPU: it copies the broadcast bias into its output before the product. Member by
    member, MKL's products sum in the same order as the batched ones, so the hidden layers are
    bitwise the same. The 256 x 1 output layer is not: a batched ``baddbmm`` with one output
    column takes another kernel than ``addmm``, which sums in another order, and that alone
    made a float32 run part from the batched critic's from its first evaluation on (issue 24).
    So its forward stays batched (its backward is member by member, ``_BatchedOutput``), and a
    float32 run is bitwise the run of the batched critic on the machines measured
    (``bench/critic_identity.py``). On one idle AVX512 EPYC core an update
    took 23-25 ms, against 26 all batched and 22-24 all 2-D (``bench/sac_update.py``)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...],
        ensemble: int = 2,
        compute_dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.ensemble = ensemble
        self.compute_dtype = compute_dtype
        dims = (obs_dim + act_dim, *hidden)
        self._hidden = [EnsembleLinear(ensemble, a, b) for a, b in itertools.pairwise(dims)]
        self.hidden = nn.ModuleList(self._hidden)
        self.out = EnsembleLinear(ensemble, dims[-1], 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """(B, obs), (B, act) -> (E, B) Q-values."""
        x = torch.cat([obs, act], dim=-1)
        dt = self.compute_dtype
        first, *rest = self._hidden
        inner = [layer.members(dt) for layer in rest]
        last = []
        for e, (w, b) in enumerate(first.members(torch.float32)):
            # In place: a product's backward does not read its output, and a fresh buffer per
            # activation is a fresh page-faulting allocation on CPU.
            h = torch.addmm(b, x, w).relu_().to(dt)
            for layer in inner:
                w_e, b_e = layer[e]
                h = torch.addmm(b_e, h, w_e).relu_()
            last.append(h)
        out = _BatchedOutput.apply(self.out.bias, torch.stack(last).float(), self.out.weight)
        return out.squeeze(-1)


class SquashedGaussianActor(nn.Module):
    """pi(a|s) = tanh(N(mu(s), sigma(s))), as in SAC and PEBBLE."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...],
        log_std_bounds: tuple[float, float],
        compute_dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, hidden, 2 * act_dim)
        self.log_std_min, self.log_std_max = log_std_bounds
        self.compute_dtype = compute_dtype
        self._linears = [m for m in self.trunk if isinstance(m, nn.Linear)]

    def _head(self, obs: torch.Tensor) -> torch.Tensor:
        # In float32 every cast below is a no-op and this is exactly ``self.trunk(obs)``.
        dt, first, last = self.compute_dtype, self._linears[0], self._linears[-1]
        x = first(obs).relu_().to(dt)  # in place, as in TwinCritic.forward
        for layer in self._linears[1:-1]:
            x = F.linear(x, layer.weight.to(dt), layer.bias.to(dt)).relu_()
        return F.linear(x.float(), last.weight, last.bias)

    def _dist(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, log_std = self._head(obs).chunk(2, dim=-1)
        # Soft clamp of log_std into its bounds (PEBBLE's parametrisation).
        log_std = torch.tanh(log_std)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (log_std + 1)
        return mu, log_std

    def _noise(self, mu: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        return torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)

    def sample_action(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """The action of ``sample`` without its log-probability (acting needs none): the same
        draw from ``generator``, so a run's random stream does not depend on which was called."""
        mu, log_std = self._dist(obs)
        return torch.tanh(mu + log_std.exp() * self._noise(mu, generator))

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparametrised sample and its log-probability."""
        mu, log_std = self._dist(obs)
        std = log_std.exp()
        eps = self._noise(mu, generator)
        u = mu + std * eps
        a = torch.tanh(u)
        log_prob = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        # log|det d tanh(u)/du| = sum log(1 - tanh(u)^2), in the numerically stable form.
        log_prob = log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return a, log_prob

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        mu, _ = self._dist(obs)
        return torch.tanh(mu)

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor, clip: float) -> torch.Tensor:
        """log pi(a|s) of given actions. Actions are clipped to +-clip first: at exactly +-1
        (where scripted experts often act) atanh is infinite."""
        a = action.clamp(-clip, clip)
        u = torch.atanh(a)
        mu, log_std = self._dist(obs)
        z = (u - mu) / log_std.exp()
        log_prob = (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        return log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
