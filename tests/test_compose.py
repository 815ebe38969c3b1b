from dataclasses import replace
from pathlib import Path

import pytest

from backend.compose import build_trainer, check_config, load_demos
from backend.demos import generate_demos
from backend.learner.config import ConfigError, DemoKind, FeedbackKind, Method
from backend.learner.trajectory import save_trajectories
from tests.conftest import tiny_config


def test_demo_file_supplies_demos_and_expert_return(tmp_path: Path) -> None:
    path = tmp_path / "d.npz"
    save_trajectories(path, generate_demos("point-reach", DemoKind.EXPERT, 3, 0), {"expert_mean_return": 7.5})
    demos, ret = load_demos(tiny_config(tmp_path, demos=2, demo_file=str(path)))
    assert len(demos) == 2 and ret == 7.5
    with pytest.raises(ConfigError, match="holds 3 demonstrations, 5 requested"):
        load_demos(tiny_config(tmp_path, demos=5, demo_file=str(path)))


def test_generated_demos_are_cached_and_reused(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, demos=2)
    first, _ = load_demos(cfg)
    cached = list((tmp_path / "data" / "demos").glob("*.npz"))
    assert len(cached) == 1
    again, _ = load_demos(cfg)
    assert [d.actions.tolist() for d in first] == [d.actions.tolist() for d in again]


def test_sac_reference_uses_no_demos_and_no_pretraining_cache(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path, method=Method.SAC)
    assert load_demos(cfg) == ([], None)
    assert build_trainer(cfg, None).pretrain_cache is None


def test_check_config_canonicalises_and_rejects(tmp_path: Path) -> None:
    cfg = tiny_config(tmp_path)
    assert check_config(replace(cfg, task="button-press-v3")).task == "button-press"
    with pytest.raises(ConfigError, match="teacher"):
        check_config(replace(cfg, teacher="nobody"))
    with pytest.raises(ConfigError, match="steps"):
        check_config(replace(cfg, steps=0))
    with pytest.raises(ConfigError, match=r"^feedback\.clips_per_query: a preference compares 2 clips"):
        check_config(replace(cfg, feedback=replace(cfg.feedback, clips_per_query=3)))
    with pytest.raises(ConfigError, match=r"^feedback\.clips_per_query: at most feedback\.pool_size"):
        check_config(
            replace(cfg, feedback=replace(cfg.feedback, kind=FeedbackKind.RANKING, clips_per_query=5, pool_size=4))
        )
    ok = replace(cfg.feedback, kind=FeedbackKind.RATING, clips_per_query=4)
    assert check_config(replace(cfg, feedback=ok)).feedback.clips_per_query == 4
