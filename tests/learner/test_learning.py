"""The whole loop learns: AILP on point-reach with oracle preferences, with 1 demonstration
and with preferences only, reaches a success rate a random policy cannot.

A uniform random policy succeeds in 6 % of point-reach episodes (mean return -42, measured over
500 episodes with ``evaluate``); P(random >= 5 of 20 successes) is under 1 %, and the
return criterion (random + 15) is far outside the random policy's spread of its mean.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from backend.compose import build_trainer
from backend.envs import make_env
from backend.learner.config import (
    EvalConfig,
    FeedbackConfig,
    FeedbackKind,
    LDREConfig,
    PretrainConfig,
    RunConfig,
    SACConfig,
)
from backend.learner.evaluation import evaluate

EVAL_EPISODES = 20


def _config(tmp: Path, demos: int) -> RunConfig:
    return RunConfig(
        task="point-reach",
        seed=0,
        steps=10_000,
        demos=demos,
        threads=1,
        data_dir=str(tmp / "data"),
        checkpoint_interval=10**9,
        sac=SACConfig(hidden_sizes=(64, 64), batch_size=128, buffer_capacity=20_000),
        ldre=LDREConfig(update_interval=2, lr=1e-3, pref_batch_size=32),
        feedback=FeedbackConfig(prefs_per_round=20, query_interval=200, pool_size=20),
        pretrain=PretrainConfig(random_steps=200, entropy_steps=600),
        eval=EvalConfig(interval=10_000, episodes=EVAL_EPISODES),
    )


def _random_baseline() -> dict[str, float]:
    rng = np.random.default_rng(0)
    metrics, _ = evaluate(make_env("point-reach", 1), lambda _o: rng.uniform(-1, 1, 2), 200, None)
    return metrics


@pytest.mark.parametrize("demos", [1, 0], ids=["one-demo", "preferences-only"])
def test_ailp_learns_point_reach(tmp_path: Path, demos: int) -> None:
    trainer = build_trainer(_config(tmp_path, demos), tmp_path / "run")
    final = trainer.train()
    random = _random_baseline()
    print(f"\n{demos} demo(s): {final['eval/success']=:.2f} {final['eval/return']=:.1f}; random: {random}")
    assert random["eval/success"] < 0.12
    assert trainer.algo.rounds.prefs.counts()["feedback/labels"] >= 900
    assert final["eval/success"] >= 0.25, final
    assert final["eval/return"] > random["eval/return"] + 15.0, (final, random)


@pytest.mark.parametrize(
    ("kind", "clips"), [(FeedbackKind.RANKING, 3), (FeedbackKind.RATING, 3)], ids=["ranking-of-3", "rating-of-3"]
)
def test_rankings_and_ratings_teach_as_preferences_do(tmp_path: Path, kind: FeedbackKind, clips: int) -> None:
    """Preferences only, no demonstration: all the learner knows comes from the answers, as many
    per round as the preference test gets, so the same thresholds (justified above) apply."""
    cfg = _config(tmp_path, 0)
    cfg = replace(cfg, feedback=replace(cfg.feedback, kind=kind, clips_per_query=clips))
    trainer = build_trainer(cfg, tmp_path / "run")
    final = trainer.train()
    random = _random_baseline()
    counts = trainer.algo.rounds.prefs.counts()
    print(f"\n{kind.value} of {clips}: {final['eval/success']=:.2f} {final['eval/return']=:.1f}; {counts}")
    assert counts["feedback/answers"] >= 900
    assert counts["feedback/comparisons"] >= 3 * counts["feedback/answers"]  # 3 pairs in each answer
    assert final["eval/success"] >= 0.25, final
    assert final["eval/return"] > random["eval/return"] + 15.0, (final, random)


def test_airl_without_preferences_runs_the_demo_loss_only(tmp_path: Path) -> None:
    cfg = _config(tmp_path, 1)
    cfg = replace(cfg, steps=400, feedback=replace(cfg.feedback, prefs_per_round=0))
    trainer = build_trainer(cfg, None)
    final = trainer.train()
    assert trainer.algo.rounds.prefs.counts()["feedback/labels"] == 0
    assert "train/ldre_pref_loss" not in final and trainer.algo.ldre.updates > 0
