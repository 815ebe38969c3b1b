"""Seeding, exact resume from checkpoints, and the shared pre-training cache."""

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from backend.compose import build_trainer, pretrain_cache_path, resume_trainer
from backend.envs import make_env
from backend.learner.config import FeedbackKind, Method, PretrainConfig, RunConfig
from backend.learner.metrics import read_metrics
from backend.learner.trainer import RecentRate, Trainer
from backend.teachers.simulated import TEACHER_PRESETS, SimulatedTeacher
from tests.conftest import tiny_config


def _params(tr: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for m in (tr.sac.actor, tr.sac.critic, tr.algo.ldre.net) for p in m.parameters()]


def _assert_same(a: Trainer, b: Trainer) -> None:
    for x, y in zip(_params(a), _params(b), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    assert a.env_steps == b.env_steps

    prefs_a, prefs_b = a.algo.rounds.prefs, b.algo.rounds.prefs  # type: ignore[attr-defined]
    assert prefs_a.answers == prefs_b.answers and prefs_a.comparisons == prefs_b.comparisons


def test_same_seed_same_run_different_seed_different_run(tmp_path: Path) -> None:
    a = build_trainer(tiny_config(tmp_path / "a"), None)
    a.train()
    b = build_trainer(tiny_config(tmp_path / "b"), None)
    b.train()
    _assert_same(a, b)
    c = build_trainer(tiny_config(tmp_path / "c", seed=1), None)
    c.train()
    assert any(not torch.equal(x, y) for x, y in zip(_params(a), _params(c), strict=True))


@pytest.mark.parametrize(
    ("kind", "clips", "gold", "penalty"),
    [
        (FeedbackKind.PREFERENCE, 2, 0.0, 0.0),
        (FeedbackKind.RANKING, 3, 0.0, 0.0),
        (FeedbackKind.RATING, 3, 0.0, 0.0),
        (FeedbackKind.PREFERENCE, 2, 0.25, 0.0),
        (FeedbackKind.PREFERENCE, 2, 0.0, 1.0),  # the LDRE's gradient penalty draws from the run's generator
    ],
)
def test_resumed_run_continues_exactly(
    tmp_path: Path, kind: FeedbackKind, clips: int, gold: float, penalty: float
) -> None:
    feedback = replace(tiny_config(tmp_path).feedback, kind=kind, clips_per_query=clips, gold_rate=gold)
    ldre = replace(tiny_config(tmp_path).ldre, gradient_penalty=penalty)
    straight = build_trainer(tiny_config(tmp_path / "s", feedback=feedback, ldre=ldre), tmp_path / "straight")
    straight.train()
    assert (
        straight.algo.rounds.prefs.counts()["feedback/comparisons"] >= straight.algo.labels() * clips * (clips - 1) // 2
    )

    # The run is shorter than one log line: what the next one would report.
    assert ("train/ldre_gradient_penalty" in straight.averager.counts) == (penalty > 0)
    cfg = tiny_config(tmp_path / "r", steps=200, feedback=feedback, ldre=ldre)
    first = build_trainer(cfg, tmp_path / "resumed")
    first.train()
    assert first.learning_steps >= 200
    # Pretend the process died after the checkpoint: a junk metrics line must not survive.
    with (tmp_path / "resumed" / "metrics.jsonl").open("a") as f:
        f.write(json.dumps({"env_steps": 10**9, "step": 10**9}) + "\n")
    second = resume_trainer(tmp_path / "resumed", steps=400)
    assert second.env_steps == first.env_steps, "resume starts at the checkpoint, not from zero"
    second.train()
    _assert_same(straight, second)
    assert straight.algo.rounds.gold == second.algo.rounds.gold  # type: ignore[attr-defined]
    assert (straight.algo.rounds.gold["asked"] > 0) == (gold > 0)  # type: ignore[attr-defined]
    steps = [r["env_steps"] for r in read_metrics(tmp_path / "resumed" / "metrics.jsonl")]
    assert max(steps) < 10**9 and steps == sorted(steps)
    evals = [r for r in read_metrics(tmp_path / "resumed" / "metrics.jsonl") if "eval/success" in r]
    straight_evals = [r for r in read_metrics(tmp_path / "straight" / "metrics.jsonl") if "eval/success" in r]
    assert [e["eval/return"] for e in evals] == [e["eval/return"] for e in straight_evals]


def test_pretraining_is_cached_and_reused(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path)
    path = pretrain_cache_path(cfg)
    assert not path.exists()
    a = build_trainer(cfg, None)
    a.train()
    assert path.exists()
    mtime = path.stat().st_mtime_ns
    b = build_trainer(cfg, None)
    b.train()
    assert path.stat().st_mtime_ns == mtime
    _assert_same(a, b)
    # Another method (here: no demonstrations) shares the same pre-training.
    c = build_trainer(replace(cfg, demos=0), None)
    assert pretrain_cache_path(c.cfg) == path
    nocache = build_trainer(replace(cfg, pretrain=replace(cfg.pretrain, cache=False)), None)
    nocache.train()
    _assert_same(a, nocache)


def test_a_run_that_takes_a_cache_checkpoints_on_its_own_schedule(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path)
    build_trainer(replace(cfg, checkpoint_interval=10_000), None).pretrain()  # as `ailp pretrain` warms it
    assert pretrain_cache_path(cfg).exists()
    at: list[int] = []
    run = build_trainer(replace(cfg, checkpoint_interval=100), tmp_path / "run",
                        on_checkpoint=lambda t, _: at.append(t.env_steps))  # fmt: skip
    run.train()
    pre = run.pretrain_done_at
    assert pre is not None and at[0] >= pre
    # Every 100 env steps from the cache's end (at the next episode end), not at the cache's 10,000.
    assert len(at) >= 3 and at[0] - pre <= 100 + 40 and at[-1] == run.env_steps, (pre, at)


def test_phases_and_schedule(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, pretrain=PretrainConfig(random_steps=80, entropy_steps=80, cache=False))
    tr = build_trainer(cfg, tmp_path / "run")
    tr.train()
    records = read_metrics(tmp_path / "run" / "metrics.jsonl")
    start = next(r for r in records if r.get("phase") == "learning_started")
    # Pre-training ends at the first episode end after random + entropy steps (40-step episodes).
    assert start["env_steps"] == 160
    assert start["sac_precision"] == str(tr.sac.compute_dtype).removeprefix("torch.")
    rounds = [r for r in records if "feedback/queries_asked" in r]
    assert [r["step"] for r in rounds] == [0, 120, 240, 360]
    assert all(r["feedback/queries_asked"] == 4 for r in rounds)
    assert tr.algo.rounds.prefs.counts()["feedback/labels"] == 16
    evals = [r["step"] for r in records if "eval/success" in r]
    assert evals == [0, 200, 400]
    assert tr.algo.ldre.updates == (tr.env_steps - 160) // cfg.ldre.update_interval


def test_sac_reference_reads_env_rewards_and_ailp_does_not(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, method=Method.SAC)
    tr = build_trainer(cfg, None)
    tr.replay.env_rewards[:50] = torch.arange(50.0)
    tr.replay.size = 50
    batch = tr.replay.sample(8, np.random.default_rng(0))
    assert torch.equal(tr._rewards(batch), batch.idx.float())  # the env's reward, even in pre-training
    ailp = build_trainer(tiny_config(tmp_path), None)
    ailp.replay.env_rewards[:50] = torch.arange(50.0)
    ailp.replay.size = 50
    ailp.pretrain_done_at = 0
    assert torch.equal(ailp._rewards(batch), -ailp.algo.ldre.phi(batch.obs, batch.actions).detach())


def test_no_preferences_is_airl(tmp_path: Path) -> None:
    tr = build_trainer(tiny_config(tmp_path, feedback=replace(RunConfig().feedback, prefs_per_round=0)), None)
    tr.train()
    assert tr.algo.rounds.prefs.counts()["feedback/labels"] == 0
    assert tr.algo.ldre.updates > 0


def test_state_entropy_reward_prefers_novel_states(tmp_path: Path) -> None:
    from backend.learner.replay import ReplayBuffer
    from backend.learner.rewards import StateEntropyReward

    buf = ReplayBuffer(2, 1, 1000, torch.device("cpu"))
    rng = np.random.default_rng(0)
    for _ in range(200):
        buf.add(rng.normal(scale=0.1, size=2), np.zeros(1), np.zeros(2), False, 0.0)
    buf.add(np.array([5.0, 5.0]), np.zeros(1), np.zeros(2), False, 0.0)
    ent = StateEntropyReward(buf, k=5)
    d = ent.knn_distance(torch.tensor([[0.0, 0.0], [5.0, 5.0]]))
    assert d[1] > 10 * d[0]


def test_stale_pretraining_cache_is_replaced_not_half_loaded(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path)
    path = pretrain_cache_path(cfg)
    path.parent.mkdir(parents=True)
    # A cache from another network layout (as an older version of the code would write).
    other = build_trainer(replace(cfg, sac=replace(cfg.sac, hidden_sizes=(8,))), None)
    torch.save(other.pretrain_state(), path)
    a = build_trainer(cfg, None)
    a.train()
    fresh = build_trainer(replace(cfg, pretrain=replace(cfg.pretrain, cache=False)), None)
    fresh.train()
    _assert_same(a, fresh)
    assert torch.load(path, weights_only=False)["sac"]["layout"] == a.sac.layout()


def test_answers_to_queries_of_a_lost_state_are_adopted(tmp_path: Path) -> None:
    """A worker restored from an older checkpoint gets answers to pairs it never asked; they
    come with their trajectories and become preferences like any other."""
    from backend.learner.feedback import Answer, Choice, PreferenceResponse
    from backend.learner.rollout import rollout

    class Source(SimulatedTeacher):
        def collect_answers(self) -> list[Answer]:
            env = make_env("point-reach", 5)
            a = rollout(env, lambda o: np.zeros(2))
            b = rollout(env, lambda o: np.ones(2))
            return [Answer(-1, PreferenceResponse(Choice.SECOND), (a, b))]

    cfg = tiny_config(tmp_path, steps=40)
    trainer = build_trainer(cfg, None, feedback=Source(TEACHER_PRESETS["oracle"], 0))
    trainer.train()
    adopted = [a for a in trainer.algo.rounds.prefs.answers if a.query_id == -1]
    assert adopted and all(a.response == PreferenceResponse(Choice.SECOND) for a in adopted)
    first = trainer.store[adopted[0].ids[0]]
    assert np.allclose(first.actions, 0.0) and len(first) == 40


def test_an_interrupt_checkpoints_mid_episode_and_the_run_resumes_from_there(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, steps=300)
    first = build_trainer(cfg, tmp_path / "run")
    episode = first.env.max_episode_steps
    learning_from = cfg.pretrain.random_steps + cfg.pretrain.entropy_steps

    def interrupt_soon(p: object) -> bool:
        # As a worker's heartbeat thread would, at any moment: here one step into an episode.
        if first.env_steps >= learning_from + episode:
            first.interrupt_requested = True
        return True

    first.train(interrupt_soon)
    assert first.stopped and first.env_steps % episode == 1  # mid-episode
    assert all(len(first.store[i]) == episode for i in first.store.recent_ids(10**6))  # whole episodes only
    second = resume_trainer(tmp_path / "run")
    assert second.env_steps == first.env_steps and second.replay.size == first.replay.size
    second.train()
    assert not second.stopped and second.learning_steps >= cfg.steps


def test_the_speed_is_recent_not_the_average_since_the_start() -> None:
    r = RecentRate(window_seconds=60)
    assert r.rate() == 0.0
    r.observe(0.0, 0)
    r.observe(5.0, 5000)
    assert r.rate() == 0.0  # five seconds are no basis for an estimate: "estimating"
    for t in range(0, 121, 10):  # 100 steps/s for two minutes...
        r.observe(float(t), 100 * t)
    assert r.rate() == pytest.approx(100)
    for t in range(130, 251, 10):  # ...then 10 steps/s: the rate follows within a window
        r.observe(float(t), 12_000 + 10 * (t - 120))
    assert r.rate() == pytest.approx(10)


def test_a_yielding_loop_sleeps_in_proportion_to_its_steps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import backend.learner.trainer as trainer_module

    slept: list[float] = []
    real_sleep = trainer_module.time.sleep
    monkeypatch.setattr(trainer_module.time, "sleep", lambda s: slept.append(s) or real_sleep(0))
    cfg = replace(tiny_config(tmp_path), steps=1, demos=0, method=Method.SAC)
    trainer = build_trainer(cfg, None)
    try:
        trainer.yield_share = 0.5
        trainer.train(lambda p: p.env_steps < 60)
    finally:
        trainer.close()
    # One sleep per environment step, each as long as the step took (half the time given away).
    assert len(slept) >= 60 and all(s > 0 for s in slept)


def test_threads_asked_for_from_another_thread_are_taken_between_steps(tmp_path: Path) -> None:
    import torch

    cfg = replace(tiny_config(tmp_path), steps=1, demos=0, method=Method.SAC, threads=1)
    trainer = build_trainer(cfg, None)
    try:
        seen: list[int] = []

        def at_episode_end(p: Any) -> bool:
            seen.append(torch.get_num_threads())
            trainer.threads_wanted = 2  # what the worker's heartbeat sets, mid-run, on an idle machine
            return p.env_steps < 120

        trainer.train(at_episode_end)
        assert seen[0] == 1 and seen[-1] == 2
    finally:
        trainer.close()
        torch.set_num_threads(1)
