import logging

import numpy as np
import pytest
import torch

from backend.learner import precision
from backend.learner.config import Precision, SACConfig
from backend.learner.networks import SquashedGaussianActor, TwinCritic
from backend.learner.precision import compute_dtype, native_bfloat16
from backend.learner.sac import SAC, Batch


def _batch(n: int = 64) -> Batch:
    g = torch.Generator().manual_seed(0)
    return Batch(
        torch.randn(n, 6, generator=g),
        torch.rand(n, 2, generator=g) * 2 - 1,
        torch.randn(n, generator=g),
        torch.randn(n, 6, generator=g),
        torch.ones(n),
    )


def test_twin_critic_members_are_independent_networks() -> None:
    critic = TwinCritic(6, 2, (16, 16))
    obs, act = torch.randn(5, 6), torch.randn(5, 2)
    q = critic(obs, act)
    assert q.shape == (2, 5)
    assert not torch.allclose(q[0], q[1])
    # A gradient of member 0's output touches only member 0's weights.
    q[0].sum().backward()
    assert critic.hidden[0].weight.grad is not None
    assert torch.count_nonzero(critic.hidden[0].weight.grad[1]) == 0
    assert torch.count_nonzero(critic.hidden[0].weight.grad[0]) > 0


def test_critic_fits_rewards_when_bootstrapping_is_negligible() -> None:
    sac = SAC(6, 2, SACConfig(hidden_sizes=(32, 32), gamma=0.01, lr=3e-3), torch.device("cpu"), seed=0)
    batch = _batch()
    first = sac.update(batch)["train/critic_loss"]
    for _ in range(200):
        last = sac.update(batch)["train/critic_loss"]
    assert last < 0.5 * first


def test_target_network_tracks_the_critic_every_second_update() -> None:
    sac = SAC(6, 2, SACConfig(hidden_sizes=(8,), tau=0.5), torch.device("cpu"), seed=0)
    before = [p.clone() for p in sac.critic_target.parameters()]
    sac.update(_batch())  # update 0: target moves
    moved = [p.clone() for p in sac.critic_target.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(before, moved, strict=True))
    sac.update(_batch())  # update 1: target stays
    assert all(torch.equal(a, b) for a, b in zip(moved, sac.critic_target.parameters(), strict=True))


def test_bf16_matmuls_stay_close_to_float32() -> None:
    fp32 = SAC(6, 2, SACConfig(hidden_sizes=(64, 64), precision=Precision.FLOAT32), torch.device("cpu"), seed=0)
    bf16 = SAC(6, 2, SACConfig(hidden_sizes=(64, 64), precision=Precision.BFLOAT16), torch.device("cpu"), seed=0)
    batch = _batch()
    for _ in range(20):
        m32 = fp32.update(batch)
        m16 = bf16.update(batch)
    assert np.isfinite(m16["train/critic_loss"]) and np.isfinite(m16["train/actor_loss"])
    assert abs(m16["train/critic_loss"] - m32["train/critic_loss"]) < 0.1 * abs(m32["train/critic_loss"]) + 1e-3
    for p, q in zip(fp32.actor.parameters(), bf16.actor.parameters(), strict=True):
        assert (p - q).abs().max() < 0.05
    # Master weights stay float32.
    assert all(p.dtype == torch.float32 for p in bf16.critic.parameters())


def test_reset_critic_keeps_the_actor() -> None:
    sac = SAC(6, 2, SACConfig(hidden_sizes=(8,)), torch.device("cpu"), seed=0)
    for _ in range(5):
        sac.update(_batch())
    actor = [p.clone() for p in sac.actor.parameters()]
    critic = [p.clone() for p in sac.critic.parameters()]
    sac.reset_critic()
    assert all(torch.equal(a, b) for a, b in zip(actor, sac.actor.parameters(), strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(critic, sac.critic.parameters(), strict=True))
    sac.update(_batch())  # the new critic is wired to its optimiser and target


def test_precision_resolves_to_the_products_dtype() -> None:
    cpu = torch.device("cpu")
    assert compute_dtype(Precision.FLOAT32, cpu) == torch.float32
    assert compute_dtype(Precision.BFLOAT16, cpu) == torch.bfloat16
    expected = torch.bfloat16 if native_bfloat16(cpu) else torch.float32
    assert compute_dtype(Precision.AUTO, cpu) == expected
    assert SAC(6, 2, SACConfig(hidden_sizes=(8,)), cpu, seed=0).compute_dtype == expected


def test_bfloat16_asked_for_where_it_is_emulated_is_kept_and_said(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    cpu = torch.device("cpu")
    for native in (True, False):
        # The CPU's features are fixed on a machine: both answers of the probe are tried here.
        monkeypatch.setattr(precision, "native_bfloat16", lambda _device, n=native: n)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=precision.__name__):
            assert compute_dtype(Precision.BFLOAT16, cpu) == torch.bfloat16
            assert compute_dtype(Precision.AUTO, cpu) == (torch.bfloat16 if native else torch.float32)
            assert compute_dtype(Precision.FLOAT32, cpu) == torch.float32
        warned = [r.getMessage() for r in caplog.records]
        assert warned == ([] if native else [warned[0]])
        assert native or ("sac.precision=bfloat16" in warned[0] and "emulated" in warned[0])


def test_bf16_networks_keep_float32_outputs_and_weights() -> None:
    # A Q-value of 1000.3 must survive: rounded to bfloat16 it would read 1000.
    critic = TwinCritic(6, 2, (16, 16), compute_dtype=torch.bfloat16)
    with torch.no_grad():
        critic.out.weight.zero_()
        critic.out.bias.fill_(1000.3)
    q = critic(torch.randn(4, 6), torch.randn(4, 2))
    assert q.dtype == torch.float32
    assert torch.all(q == torch.tensor(1000.3))
    # The hidden layers do multiply in bfloat16: outputs differ from a float32 twin's.
    twin = TwinCritic(6, 2, (16, 16))
    twin.load_state_dict(critic.state_dict())
    with torch.no_grad():
        critic.out.weight.normal_()
        twin.out.weight.copy_(critic.out.weight)
    obs, act = torch.randn(64, 6), torch.randn(64, 2)
    diff = (critic(obs, act) - twin(obs, act)).abs().max()
    assert 0 < diff < 0.1
    actor = SquashedGaussianActor(6, 2, (16, 16), (-5.0, 2.0), compute_dtype=torch.bfloat16)
    a, logp = actor.sample(torch.randn(5, 6))
    assert a.dtype == torch.float32 and logp.dtype == torch.float32
    logp.sum().backward()
    assert all(p.grad is not None and p.grad.dtype == torch.float32 for p in actor.parameters())


def test_bf16_input_layers_see_millimetres() -> None:
    # 0.700 and 0.701 are one bfloat16 number; the float32 input layer tells them apart (a
    # network with bfloat16 inputs gives both exactly the same output, for any weights).
    obs = torch.full((1, 6), 0.700)
    near = obs + 0.001
    assert torch.equal(obs.bfloat16(), near.bfloat16())
    act = torch.zeros(1, 2)
    critics, actors = [], []
    for seed in range(5):
        torch.manual_seed(seed)
        critic = TwinCritic(6, 2, (64, 64), compute_dtype=torch.bfloat16)
        critics.append(not torch.equal(critic(obs, act), critic(near, act)))
        actor = SquashedGaussianActor(6, 2, (64, 64), (-5.0, 2.0), compute_dtype=torch.bfloat16)
        actors.append(not torch.equal(actor.mean_action(obs), actor.mean_action(near)))
    assert sum(critics) >= 3 and sum(actors) >= 3


def _batched_forward(critic: TwinCritic, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """The twin critic as it was before its hidden layers ran member by member: one ``baddbmm``
    per layer over the stacked weights (the same parameters, the same maths)."""

    def layer(lin: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(lin.bias.to(x.dtype), x, lin.weight.to(x.dtype))

    x = torch.cat([obs, act], dim=-1).unsqueeze(0).expand(critic.ensemble, -1, -1)
    x = torch.relu(layer(critic.hidden[0], x)).to(critic.compute_dtype)
    for lin in critic.hidden[1:]:
        x = torch.relu(layer(lin, x))
    return layer(critic.out, x.float()).squeeze(-1)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_critic_computes_the_batched_one(dtype: torch.dtype) -> None:
    critic = TwinCritic(39, 4, (64, 64, 64), compute_dtype=dtype)
    obs, act = torch.randn(256, 39), torch.rand(256, 4) * 2 - 1
    new, old = critic(obs, act), _batched_forward(critic, obs, act)
    # float32: the same products up to summation order; bfloat16: one rounding of 8 bits.
    tol = 1e-5 if dtype == torch.float32 else 2e-2
    assert new.shape == old.shape == (2, 256)
    assert torch.allclose(new, old, rtol=tol, atol=tol)
    grads = []
    for q in (new, old):
        critic.zero_grad()
        q.square().sum().backward()
        grads.append([p.grad.clone() for p in critic.parameters() if p.grad is not None])
    assert len(grads[0]) == len(grads[1]) == 8
    for g_new, g_old in zip(*grads, strict=True):
        assert torch.allclose(g_new, g_old, rtol=10 * tol, atol=10 * tol)


def _thirty_updates(
    cfg: SACConfig, monkeypatch: pytest.MonkeyPatch, forward: object | None
) -> tuple[SAC, list[dict[str, float]]]:
    """30 updates from one seed on one stream of batches at the paper's sizes, with the critic's
    forward replaced by ``forward`` where one is given."""
    if forward is not None:
        monkeypatch.setattr(TwinCritic, "forward", forward)
    sac = SAC(39, 4, cfg, torch.device("cpu"), seed=3)
    g = torch.Generator().manual_seed(4)
    metrics = []
    for _ in range(30):
        batch = Batch(
            torch.randn(128, 39, generator=g),
            torch.rand(128, 4, generator=g) * 2 - 1,
            torch.randn(128, generator=g),
            torch.randn(128, 39, generator=g),
            (torch.rand(128, generator=g) > 0.01).float(),
        )
        metrics.append(sac.update(batch))
    monkeypatch.undo()
    return sac, metrics


def test_first_updates_of_a_fixed_seed_match_the_batched_critic(monkeypatch: pytest.MonkeyPatch) -> None:
    """Old against new, within a tolerance that holds on any BLAS. Where a machine's 2-D and
    batched products sum in different orders, gradients differ by about 1e-7 relative, and as
    Adam's step is the gradient over its running scale, where a gradient is near zero that can
    change the step's sign. The stated tolerance: the losses agree to 1e-4 relative, the weights
    on average to 2 % of one Adam step (lr) and each to 3 steps, while the 30 updates move each
    of the critic's weights by 5-8 steps on average."""
    cfg = SACConfig(precision=Precision.FLOAT32, batch_size=128)
    new, m_new = _thirty_updates(cfg, monkeypatch, None)
    old, m_old = _thirty_updates(cfg, monkeypatch, _batched_forward)
    for a, b in zip(m_new, m_old, strict=True):
        for key in ("train/critic_loss", "train/actor_loss", "train/entropy"):
            assert a[key] == pytest.approx(b[key], rel=1e-4, abs=1e-5), key
    for net in ("actor", "critic", "critic_target"):
        for (name, p), q in zip(getattr(new, net).named_parameters(), getattr(old, net).parameters(), strict=True):
            d = (p - q).abs() / cfg.lr
            assert d.mean() <= 0.02 and d.max() <= 3.0, f"{net}.{name}: {d.mean():.4f}, {d.max():.2f} steps"
    # And the updates did move the weights, by far more than the tolerance.
    fresh = SAC(39, 4, cfg, torch.device("cpu"), seed=3)
    for p, q in zip(new.critic.parameters(), fresh.critic.parameters(), strict=True):
        assert (p - q).abs().mean() / cfg.lr > 2.0  # 100 times the tolerance on the mean


def _products_sum_alike() -> bool:
    """Whether this machine's BLAS sums the critic's hidden-layer products, 2-D, in the order of
    the batched product (MKL does on the machines measured; nothing promises it elsewhere)."""
    g = torch.Generator().manual_seed(0)
    for in_dim in (43, 256):
        x, w = torch.randn(2, 128, in_dim, generator=g), torch.randn(2, in_dim, 256, generator=g)
        b = torch.randn(2, 1, 256, generator=g)
        batched = torch.baddbmm(b, x, w)
        if not all(torch.equal(torch.addmm(b[e], x[e], w[e]), batched[e]) for e in range(2)):
            return False
    return True


def test_float32_updates_are_bitwise_those_of_the_batched_critic(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the hidden layers' products agree bitwise, so do 30 whole updates: the output layer,
    whose 2-D product sums in another order than the batched one on every machine measured,
    is batched. A 2-D output layer fails this (it made issue 24's learning check part)."""
    if not _products_sum_alike():
        pytest.skip("this machine's BLAS sums 2-D and batched products in different orders")
    cfg = SACConfig(precision=Precision.FLOAT32, batch_size=128)
    new, m_new = _thirty_updates(cfg, monkeypatch, None)
    old, m_old = _thirty_updates(cfg, monkeypatch, _batched_forward)
    assert m_new == m_old
    for net in ("actor", "critic", "critic_target", "log_temperature"):
        a, b = getattr(new, net), getattr(old, net)
        pairs = zip(a.parameters(), b.parameters(), strict=True) if isinstance(a, torch.nn.Module) else [(a, b)]
        for p, q in pairs:
            assert torch.equal(p, q), net


def test_acting_draws_what_sampling_draws() -> None:
    actor = SquashedGaussianActor(6, 2, (16, 16), (-5.0, 2.0))
    obs = torch.randn(3, 6)
    g1, g2 = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    for _ in range(3):  # and the generators stay in step
        a, _ = actor.sample(obs, g1)
        assert torch.equal(actor.sample_action(obs, g2), a)
    assert not torch.equal(actor.sample_action(obs, g2), a)
