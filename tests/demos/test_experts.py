from pathlib import Path

import numpy as np
import pytest

from backend.demos import DemoError, generate_demos, load_stats
from backend.envs.metaworld_env import METAWORLD_TASKS
from backend.learner.config import DemoKind
from backend.learner.trajectory import load_trajectories, save_trajectories


def test_expert_succeeds_and_imperfect_is_worse_on_button_press() -> None:
    expert = generate_demos("button-press", DemoKind.EXPERT, 3, seed=0)
    imperfect = generate_demos("button-press", DemoKind.IMPERFECT, 3, seed=0)
    assert all(d.success for d in expert)
    assert np.mean([d.true_return for d in imperfect]) < 0.7 * np.mean([d.true_return for d in expert])


def test_demos_are_reproducible() -> None:
    a = generate_demos("point-reach", DemoKind.IMPERFECT, 2, seed=4)
    b = generate_demos("point-reach", DemoKind.IMPERFECT, 2, seed=4)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.actions, y.actions)


def test_save_load_roundtrip(tmp_path: Path) -> None:
    demos = generate_demos("point-reach", DemoKind.EXPERT, 3, seed=1)
    path = tmp_path / "d.npz"
    save_trajectories(path, demos, {"task": "point-reach", "expert_mean_return": -5.0})
    loaded, meta = load_trajectories(path)
    assert meta["expert_mean_return"] == -5.0 and len(loaded) == 3
    for x, y in zip(demos, loaded, strict=True):
        for name in ("obs", "actions", "rewards", "successes", "qpos", "qvel"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))


def test_malformed_demo_file_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, foo=np.zeros(3))
    with pytest.raises(ValueError, match="not a trajectory file"):
        load_trajectories(path)


def test_no_scripted_expert_for_gym_tasks() -> None:
    with pytest.raises(DemoError, match="--demo-file"):
        generate_demos("Pendulum-v1", DemoKind.EXPERT, 1, seed=0)


def test_recorded_statistics_cover_every_task() -> None:
    """stats.json (written by bench/demos.py over 100 rollouts) meets the issue's bar."""
    stats = load_stats()
    for task in METAWORLD_TASKS:
        entry = stats[task]
        assert entry["expert"]["episodes"] >= 100 and entry["imperfect"]["episodes"] >= 100
        assert entry["imperfect"]["success_rate"] < 0.5
        assert entry["imperfect"]["mean_return"] < 0.6 * entry["expert"]["mean_return"]
