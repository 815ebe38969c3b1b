"""The sign convention: after training on expert demos vs random samples, -phi (the reward)
must be higher on held-out expert (s, a) than on random (s, a) (ailp-notes.md, section 1)."""

import numpy as np
import pytest
import torch

from backend.demos import generate_demos
from backend.learner.config import DemoKind, LDREConfig, SACConfig
from backend.learner.ldre import LDRE
from backend.learner.sac import SAC
from backend.learner.trajectory_store import TrajectoryStore


def test_minus_phi_is_higher_on_expert_than_on_random_actions() -> None:
    torch.manual_seed(0)
    demos = generate_demos("point-reach", DemoKind.EXPERT, 12, seed=0)
    train, held_out = demos[:8], demos[8:]
    d_obs = torch.as_tensor(np.concatenate([d.obs for d in train]))
    d_act = torch.as_tensor(np.concatenate([d.actions for d in train]))
    rng = np.random.default_rng(0)
    ldre = LDRE(4, 2, LDREConfig(), torch.device("cpu"))
    actor = SAC(4, 2, SACConfig(hidden_sizes=(16,)), torch.device("cpu"), seed=0).actor
    store = TrajectoryStore(torch.device("cpu"))
    for _ in range(300):
        i = torch.from_numpy(rng.integers(0, d_obs.shape[0], 128))
        # "Policy" samples: the same states with uniform random actions.
        r_act = torch.as_tensor(rng.uniform(-1, 1, (128, 2)), dtype=torch.float32)
        ldre.update((d_obs[i], r_act), (d_obs[i], d_act[i]), [], store, actor)
    h_obs = torch.as_tensor(np.concatenate([d.obs for d in held_out]))
    h_act = torch.as_tensor(np.concatenate([d.actions for d in held_out]))
    h_rand = torch.as_tensor(rng.uniform(-1, 1, tuple(h_act.shape)), dtype=torch.float32)
    with torch.no_grad():
        reward_expert = -ldre.phi(h_obs, h_act)
        reward_random = -ldre.phi(h_obs, h_rand)
    assert reward_expert.mean() > reward_random.mean() + 0.5
    assert (reward_expert > reward_random).float().mean() > 0.8


def test_log_prob_is_finite_for_actions_at_the_bounds() -> None:
    actor = SAC(4, 2, SACConfig(hidden_sizes=(16,)), torch.device("cpu"), seed=0).actor
    obs = torch.zeros(3, 4)
    act = torch.tensor([[1.0, -1.0], [1.0, 1.0], [0.0, 0.5]])
    lp = actor.log_prob(obs, act, clip=1 - 1e-4)
    assert torch.isfinite(lp).all()


def test_log_prob_matches_sampled_log_prob() -> None:
    sac = SAC(4, 2, SACConfig(hidden_sizes=(16,)), torch.device("cpu"), seed=0)
    obs = torch.randn(256, 4)
    a, lp = sac.actor.sample(obs, sac.generator)
    lp2 = sac.actor.log_prob(obs, a, clip=1 - 1e-7)
    close = (a.abs() < 0.999).all(dim=-1)
    torch.testing.assert_close(lp[close], lp2[close], atol=1e-3, rtol=1e-3)


def _random_store(n: int, seed: int) -> TrajectoryStore:
    """``n`` trajectories of 10 random steps (4-d observations, 2-d actions)."""
    from backend.learner.trajectory import Trajectory

    store = TrajectoryStore(torch.device("cpu"))
    rng = np.random.default_rng(seed)
    for _ in range(n):
        z = np.zeros(10)
        store.add(
            Trajectory(
                obs=rng.normal(size=(10, 4)).astype(np.float32),
                actions=rng.uniform(-1, 1, (10, 2)).astype(np.float32),
                next_obs=np.zeros((10, 4), np.float32),
                rewards=z,
                successes=z.astype(bool),
                terminated=z.astype(bool),
                qpos=np.zeros((11, 1)),
                qvel=np.zeros((11, 1)),
            )
        )
    return store


def test_preference_loss_trains_phi_but_not_the_policy() -> None:
    """Gradients of L_pref flow into phi only: log pi_k is a constant."""
    from backend.learner.expansion import Comparison

    torch.manual_seed(0)
    sac = SAC(4, 2, SACConfig(hidden_sizes=(16,)), torch.device("cpu"), seed=0)
    ldre = LDRE(4, 2, LDREConfig(hidden_sizes=(16,), lr=1e-2), torch.device("cpu"))
    store = _random_store(2, seed=0)
    actor_before = [p.detach().clone() for p in sac.actor.parameters()]
    prefs = [Comparison(0, 1, 1.0)]
    r_before = ldre.trajectory_scores([0, 1], store, sac.actor)
    for _ in range(50):
        ldre.update(None, None, prefs, store, sac.actor)
    r_after = ldre.trajectory_scores([0, 1], store, sac.actor)
    assert (r_after[0] - r_after[1]) > (r_before[0] - r_before[1])
    assert r_after[0] - r_after[1] >= ldre.cfg.margin - 1e-6
    for p, q in zip(actor_before, sac.actor.parameters(), strict=True):
        torch.testing.assert_close(p, q)


def _train_on_separable(gradient_penalty: float) -> tuple[float, torch.Tensor]:
    """Expert (s, a) at a = +0.5, policy (s, a) at a = -0.5: a classifier can make phi as steep
    between them as it likes."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    ldre = LDRE(2, 1, LDREConfig(lr=3e-3, gradient_penalty=gradient_penalty), torch.device("cpu"))
    actor = SAC(2, 1, SACConfig(hidden_sizes=(16,)), torch.device("cpu"), seed=0).actor
    store = TrajectoryStore(torch.device("cpu"))
    metrics: dict[str, float] = {}
    for _ in range(400):
        obs = torch.as_tensor(rng.uniform(-1, 1, (128, 2)), dtype=torch.float32)
        demo = (obs, torch.full((128, 1), 0.5))
        policy = (obs, torch.full((128, 1), -0.5))
        mix = torch.as_tensor(rng.uniform(size=(128, 1)), dtype=torch.float32)
        metrics = ldre.update(policy, demo, [], store, actor, mix)
    between = torch.cat([torch.as_tensor(rng.uniform(-1, 1, (256, 2)), dtype=torch.float32),
                         torch.as_tensor(rng.uniform(-0.5, 0.5, (256, 1)), dtype=torch.float32)], dim=-1)  # fmt: skip
    between.requires_grad_(True)
    (grad,) = torch.autograd.grad(ldre.net(between).sum(), between)
    return metrics.get("train/ldre_gradient_penalty", float("nan")), grad.norm(dim=-1)


def test_the_gradient_penalty_keeps_phi_from_sharpening_between_the_classes() -> None:
    unpenalised, steep = _train_on_separable(0.0)
    penalty, gentle = _train_on_separable(10.0)
    assert np.isnan(unpenalised)  # off: neither computed nor reported
    assert penalty < 0.5
    # Without it the gradient between the classes grows far past 1; with it, it stays near 1.
    assert steep.median() > 5.0
    assert abs(float(gentle.median()) - 1.0) < 0.2


def test_the_preference_loss_runs_each_distinct_trajectory_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """A minibatch naming a trajectory in several pairs runs it through phi and the actor once; the
    loss and phi's gradients agree with running every mention (the code before) to rounding."""
    from backend.learner import ldre as ldre_module
    from backend.learner.expansion import Comparison

    sac = SAC(4, 2, SACConfig(hidden_sizes=(16,)), torch.device("cpu"), seed=0)
    store = _random_store(4, seed=1)
    prefs = [Comparison(a, b, 1.0) for a in range(4) for b in range(a + 1, 4)]  # 12 mentions of 4

    def loss_grads_and_trained() -> tuple[torch.Tensor, list[int], torch.Tensor, torch.Tensor]:
        torch.manual_seed(0)
        ldre = LDRE(4, 2, LDREConfig(hidden_sizes=(16,), margin=10.0), torch.device("cpu"))  # every pair active
        rows: list[int] = []
        hook = ldre.net.register_forward_hook(lambda _m, args, _o: rows.append(args[0].shape[0]))
        loss = ldre.pref_loss(prefs, store, sac.actor)
        hook.remove()
        loss.backward()
        grads = torch.cat([p.grad.flatten() for p in ldre.net.parameters() if p.grad is not None])
        for _ in range(20):  # the first updates of a run, on the same labels
            ldre.update(None, None, prefs[::2], store, sac.actor)
        return loss.detach(), rows, grads, torch.cat([p.detach().flatten() for p in ldre.net.parameters()])

    loss, rows, grads, trained = loss_grads_and_trained()
    assert rows == [40]
    monkeypatch.setattr(ldre_module, "distinct", lambda ids, device: (list(ids), torch.arange(len(ids))))
    old_loss, old_rows, old_grads, old_trained = loss_grads_and_trained()
    assert old_rows == [120]
    assert float(loss) > 0
    torch.testing.assert_close(loss, old_loss, rtol=1e-6, atol=0)
    torch.testing.assert_close(grads, old_grads, rtol=0, atol=1e-5 * float(old_grads.abs().max()))
    # After 20 Adam steps (lr 3e-4: at most 6e-3 of movement), every weight within 1e-4 of the
    # code before; Adam's normalised step magnifies the rounding of small gradients. phi's output
    # bias is left out: a constant cancels in R(xi1) - R(xi2), so L_pref's gradient of it is
    # rounding noise either way, which Adam turns into moves of about lr.
    torch.testing.assert_close(trained[:-1], old_trained[:-1], rtol=0, atol=1e-4)
    torch.manual_seed(0)
    fresh = LDRE(4, 2, LDREConfig(hidden_sizes=(16,)), torch.device("cpu"))
    untrained = torch.cat([p.detach().flatten() for p in fresh.net.parameters()])
    assert float((trained - untrained).abs().max()) > 1e-3  # it trained
