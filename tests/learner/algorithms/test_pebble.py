"""PEBBLE's own pieces: the ensemble's Bradley-Terry loss, disagreement selection, and
sampling-time rewards being the relabelled replay."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from backend.learner.algorithms.reward_ensemble import RewardEnsemble
from backend.learner.config import PebbleConfig, Precision
from backend.learner.expansion import Comparison
from backend.learner.query import DisagreementSelector, EntropySelector
from backend.learner.replay import ReplayBuffer
from backend.learner.rewards import CachedReward
from backend.learner.trajectory_store import TrajectoryStore, distinct
from tests import factories as f

CPU = torch.device("cpu")


def _store(n: int) -> TrajectoryStore:
    store = TrajectoryStore(CPU)
    for seed in range(n):
        store.add(f.point_reach_trajectory(seed))
    return store


def _ensemble(**kw: object) -> RewardEnsemble:
    cfg = PebbleConfig(hidden_sizes=(32, 32), **kw)  # type: ignore[arg-type]
    return RewardEnsemble(4, 2, cfg, CPU, seed=0)


def test_the_loss_is_cross_entropy_of_summed_rewards_with_equal_as_one_half() -> None:
    store = _store(2)
    ens = _ensemble()
    r = torch.as_tensor(ens.returns([0, 1], store))  # (E, 2)
    diff = r[:, 0] - r[:, 1]
    for target in (1.0, 0.0, 0.5):
        loss, _ = ens.loss([Comparison(0, 1, target)], store)
        expect = torch.nn.functional.binary_cross_entropy_with_logits(diff, torch.full_like(diff, target))
        torch.testing.assert_close(loss, expect.float(), rtol=1e-5, atol=1e-5)


def test_training_fits_the_labels_and_stops_at_the_accuracy_threshold() -> None:
    """Labels from the true returns: the ensemble learns to order the trajectories."""
    store = _store(12)
    true = [store[i].true_return for i in range(12)]
    prefs = [Comparison(a, b, 1.0 if true[a] > true[b] else 0.0) for a in range(12) for b in range(a + 1, 12)]
    ens = _ensemble(max_epochs=200, lr=1e-3)
    _, acc_before = ens.loss(prefs, store)
    m = ens.train(prefs, store, np.random.default_rng(0))
    assert m["train/reward_accuracy"] > 0.97 and m["train/reward_epochs"] < 200  # stopped early
    _, acc_after = ens.loss(prefs, store)
    assert float(acc_after.min()) > 0.9 > float(acc_before.mean())
    assert ens.updates == 1


def test_disagreement_picks_the_pairs_the_members_disagree_on() -> None:
    # Two members agree on every pair except (0, 1), where they order it opposite ways.
    scores = np.array([[5.0, -5.0, 0.0, 0.1], [-5.0, 5.0, 0.0, 0.1]])
    pick = DisagreementSelector().select(
        [0, 1, 2, 3], 1, lambda ids: scores[:, list(ids)], np.random.default_rng(0), set()
    )
    assert pick == [(0, 1)]
    # Entropy on the ensemble's mean P: (0, 1) has mean P 1/2 too, but so do the near-ties.
    ent = EntropySelector().select([0, 1, 2, 3], 6, lambda ids: scores[:, list(ids)], np.random.default_rng(0), set())
    assert (0, 1) in ent[:3]


def test_sampling_time_rewards_are_the_relabelled_buffer() -> None:
    """After every reward update, the rewards SAC samples equal those of a replay relabelled
    in chunks by the new ensemble (PEBBLE's relabelling, without its cost)."""
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(4, 2, 600, CPU)
    for _ in range(500):
        buf.add(rng.normal(size=4), rng.uniform(-1, 1, 2), rng.normal(size=4), False, 0.0)
    store = _store(6)
    ens = _ensemble()
    cached = CachedReward(ens.reward, lambda: ens.updates, buf)  # what PEBBLE trains SAC on
    relabelled = torch.zeros(buf.capacity)
    for update in range(3):
        prefs = [Comparison(a, a + 1, 1.0 if (a + update) % 2 else 0.0) for a in range(5)]
        ens.train(prefs, store, rng)
        for _ in range(2):
            for start in range(0, buf.size, 128):  # B-Pref relabels in chunks
                end = min(buf.size, start + 128)
                relabelled[start:end] = ens.reward(buf.obs[start:end], buf.actions[start:end])
            for _ in range(4):  # batches overlap: a cached reward must still be this update's
                t = buf.sample(256, rng)
                torch.testing.assert_close(ens.reward(t.obs, t.actions), relabelled.index_select(0, t.idx))
                torch.testing.assert_close(cached(t), relabelled.index_select(0, t.idx))
            for _ in range(150):  # new transitions under the same ensemble, overwriting the oldest once full
                buf.add(rng.normal(size=4), rng.uniform(-1, 1, 2), rng.normal(size=4), False, 0.0)
    assert buf.adds == 1400 > 2 * buf.capacity  # the ring wrapped: rewritten slots were recomputed


def test_demonstrations_reach_a_method_only_when_it_reads_them(tmp_path: object) -> None:
    """BC+PEBBLE takes those given before its first step into its clone; PEBBLE never takes any
    (so none is marked used without being trained on); AILP takes them at its updates."""
    from dataclasses import replace
    from pathlib import Path

    from backend.compose import build_trainer
    from backend.learner.config import Method
    from tests.conftest import tiny_config

    class Uploads:
        """A teacher's feedback source holding one uploaded demonstration."""

        def __init__(self) -> None:
            self.waiting = [f.point_reach_trajectory(50)]
            self.taken = 0

        def submit_queries(self, queries: object) -> None:
            pass

        def collect_answers(self) -> list[object]:
            return []

        def collect_demonstrations(self) -> list[object]:
            out, self.waiting = self.waiting, []
            self.taken += len(out)
            return out

        def state_dict(self) -> dict[str, object]:
            return {}

        def load_state_dict(self, state: object) -> None:
            pass

    taken = {}
    for method in (Method.BC_PEBBLE, Method.PEBBLE, Method.AILP):
        cfg = replace(tiny_config(Path(str(tmp_path)) / method.value), method=method, steps=200)
        source = Uploads()
        trainer = build_trainer(cfg, None, source)  # type: ignore[arg-type]
        try:
            start = len(trainer.demos)
            trainer.train()
            taken[method] = (source.taken, len(trainer.demos) - start)
        finally:
            trainer.close()
    assert taken[Method.BC_PEBBLE] == (1, 1)
    assert taken[Method.PEBBLE] == (0, 0)
    assert taken[Method.AILP] == (1, 1)


def test_cached_rewards_train_as_rewards_computed_for_every_batch(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The cache changes the work, not the learning: a fixed-seed run's first updates with each
    batch's rewards computed afresh (as before the cache) give the same networks, to the
    products' rounding (a reward computed in a batch of another size may differ in its last
    bits, and SAC's updates carry that on), far below what the updates themselves moved."""
    from backend.compose import build_trainer
    from backend.learner.algorithms.pebble import PEBBLE
    from backend.learner.config import Method
    from tests.conftest import tiny_config

    cfg = replace(tiny_config(tmp_path, method=Method.PEBBLE, steps=60),
                  pebble=PebbleConfig(hidden_sizes=(16, 16), max_epochs=3, poll_interval=10))  # fmt: skip
    start = [p.detach().clone() for p in build_trainer(cfg, None).sac.actor.parameters()]
    cached = build_trainer(cfg, None)
    cached.train()
    monkeypatch.setattr(PEBBLE, "reward", lambda self, batch: self.ensemble.reward(batch.obs, batch.actions))
    fresh = build_trainer(cfg, None)
    fresh.train()
    assert cached.algo.ensemble.updates == fresh.algo.ensemble.updates >= 1  # type: ignore[attr-defined]
    with torch.no_grad():
        pairs = [(s, c.detach(), f.detach()) for s, c, f in zip(start, cached.sac.actor.parameters(),
                 fresh.sac.actor.parameters(), strict=True)]  # fmt: skip
    moved = max(float((c - s).abs().max()) for s, c, _ in pairs)
    apart = max(float((c - f).abs().max()) for _, c, f in pairs)
    assert apart <= 1e-5 and apart < moved / 1000


def test_in_place_activations_train_bitwise_as_fresh_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    """The in-place LeakyReLU of the reward members changes memory traffic, never a number."""
    from backend.learner.algorithms import reward_ensemble

    store = _store(8)
    true = [store[i].true_return for i in range(8)]
    prefs = [Comparison(a, b, 1.0 if true[a] > true[b] else 0.5) for a in range(8) for b in range(a + 1, 8)]

    def trained() -> tuple[dict[str, float], list[torch.Tensor]]:
        ens = _ensemble(max_epochs=5, batch_size=8)
        metrics = ens.train(prefs, store, np.random.default_rng(3))
        return metrics, [p.detach().clone() for p in ens.members.parameters()]

    in_place_metrics, in_place = trained()
    inplace_flags = [m.inplace for m in _ensemble().members.modules() if isinstance(m, torch.nn.LeakyReLU)]
    assert inplace_flags and all(inplace_flags)
    fresh_member = reward_ensemble._member
    monkeypatch.setattr(reward_ensemble, "_member", lambda d, h: fresh_member(d, h, inplace=False))
    assert not any(m.inplace for m in _ensemble().members.modules() if isinstance(m, torch.nn.LeakyReLU))
    fresh_metrics, fresh = trained()
    assert in_place_metrics == fresh_metrics
    assert all(torch.equal(a, b) for a, b in zip(in_place, fresh, strict=True))
    assert not torch.equal(in_place[0], _ensemble().members[0][0].weight)  # it trained


def test_bfloat16_rewards_follow_the_float32_ones_and_still_fit_the_labels() -> None:
    store = _store(12)
    true = [store[i].true_return for i in range(12)]
    prefs = [Comparison(a, b, 1.0 if true[a] > true[b] else 0.0) for a in range(12) for b in range(a + 1, 12)]
    assert _ensemble().compute_dtype == torch.float32  # the default: the grids' cells ran so
    fp32, bf16 = _ensemble(), _ensemble(precision=Precision.BFLOAT16)
    assert bf16.compute_dtype == torch.bfloat16
    bf16.members.load_state_dict(fp32.members.state_dict())
    obs, actions, _, _ = store.gather(list(range(12)))
    exact, mixed = fp32.member_rewards(obs, actions), bf16.member_rewards(obs, actions)
    assert mixed.dtype == torch.float32 and mixed.shape == exact.shape
    assert not torch.equal(mixed, exact)  # the products did run in bfloat16
    torch.testing.assert_close(mixed, exact, rtol=0, atol=0.02)  # rewards lie in [-1, 1]
    bf16 = _ensemble(precision=Precision.BFLOAT16, max_epochs=200, lr=1e-3)
    m = bf16.train(prefs, store, np.random.default_rng(0))
    assert all(p.dtype == torch.float32 for p in bf16.members.parameters())
    _, acc = bf16.loss(prefs, store)
    assert m["train/reward_epochs"] >= 1 and float(acc.min()) > 0.9


def test_a_trajectory_named_in_many_labels_runs_through_the_members_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each distinct trajectory of a minibatch is one forward pass; the loss, its gradients and a
    few epochs of training agree with running every mention (the code before) to rounding."""
    from backend.learner.algorithms import reward_ensemble

    store = _store(6)
    true = [store[i].true_return for i in range(6)]
    prefs = [Comparison(a, b, 1.0 if true[a] > true[b] else 0.0) for a in range(6) for b in range(a + 1, 6)]
    rows: list[int] = []
    ens = _ensemble(max_epochs=5, batch_size=8)
    hook = ens.members[0][0].register_forward_hook(lambda _m, args, _o: rows.append(args[0].shape[0]))
    loss, acc = ens.loss(prefs, store)  # 15 labels, 30 mentions of 6 trajectories
    hook.remove()
    assert rows == [sum(len(store[i].actions) for i in range(6))]
    loss.backward()
    grads = [p.grad.clone() for p in ens.members.parameters() if p.grad is not None]

    def every_mention(ids: list[int], device: torch.device) -> tuple[list[int], torch.Tensor]:
        return list(ids), torch.arange(len(ids), device=device)

    monkeypatch.setattr(reward_ensemble, "distinct", every_mention)
    before = _ensemble(max_epochs=5, batch_size=8)
    old_loss, old_acc = before.loss(prefs, store)
    old_loss.backward()
    torch.testing.assert_close(loss, old_loss, rtol=1e-6, atol=0)
    assert torch.equal(acc, old_acc)
    old_grads = [p.grad for p in before.members.parameters() if p.grad is not None]
    assert len(grads) == len(old_grads) > 0
    new_flat, old_flat = torch.cat([g.flatten() for g in grads]), torch.cat([g.flatten() for g in old_grads])
    # Sums in another order: each element agrees to float32 rounding of the largest gradient.
    torch.testing.assert_close(new_flat, old_flat, rtol=0, atol=1e-5 * float(old_flat.abs().max()))

    # Training: the same epochs and metrics, and weights within rounding after 5 epochs.
    trained = _ensemble(max_epochs=5, batch_size=8)
    old_metrics = before.train(prefs, store, np.random.default_rng(3))
    monkeypatch.setattr(reward_ensemble, "distinct", distinct)
    metrics = trained.train(prefs, store, np.random.default_rng(3))
    assert metrics["train/reward_epochs"] == old_metrics["train/reward_epochs"] == 5
    assert metrics["train/reward_accuracy"] == pytest.approx(old_metrics["train/reward_accuracy"], abs=1e-9)
    for p, q in zip(trained.members.parameters(), before.members.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6)
    assert not torch.equal(trained.members[0][0].weight, _ensemble().members[0][0].weight)  # it trained
