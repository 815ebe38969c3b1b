"""Warm starts: which seed a new run takes, which seeds an idle worker warms, ``ailp pretrain``."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from backend.cli import main
from backend.compose import build_trainer, pretrain_cache_path
from backend.learner.config import ConfigError, Method, PretrainConfig, RunConfig, SACConfig
from backend.warm_start import cache_ready, choose_seed, parse_seeds, partial_dir, seeds_to_warm, warm
from tests.conftest import tiny_config


def test_seeds_parse_as_ranges_and_lists() -> None:
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,2,7") == [0, 2, 7]
    assert parse_seeds("0-2, 9,1") == [0, 1, 2, 9]
    for bad in ("3-1", "x", "-2", "0-99999"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


def test_a_new_run_takes_a_ready_seed_and_idle_workers_warm_the_next(tmp_path: Path) -> None:
    cfg = replace(tiny_config(tmp_path), pretrain=PretrainConfig(random_steps=40, entropy_steps=40))
    assert choose_seed(cfg, taken=[]) == 0  # nothing warm: the lowest seed
    assert choose_seed(cfg, taken=[0, 1]) == 2
    assert seeds_to_warm(cfg, taken=[0], ahead=2) == [1, 2]
    path = warm(replace(cfg, seed=2))
    assert path == pretrain_cache_path(replace(cfg, seed=2)) and path.is_file()
    # The ready seed wins over lower ones, taken or not; a taken ready one beats waiting.
    assert choose_seed(cfg, taken=[]) == 2
    assert choose_seed(cfg, taken=[2]) == 2
    assert seeds_to_warm(cfg, taken=[0], ahead=2) == [1]
    assert seeds_to_warm(cfg, taken=[0], ahead=0) == []
    # Other settings are another cache: nothing is ready for them.
    other = replace(cfg, pretrain=PretrainConfig(random_steps=40, entropy_steps=41))
    assert choose_seed(other, taken=[]) == 0 and not cache_ready(replace(other, seed=2))
    # A method without state-entropy pre-training has no cache to take or to warm.
    sac = replace(cfg, method=Method.SAC)
    assert choose_seed(sac, taken=[0]) == 1 and seeds_to_warm(sac, taken=[], ahead=2) == []
    assert warm(sac) is None


def test_a_warm_start_skips_pretraining_and_a_stopped_warm_caches_nothing(tmp_path: Path) -> None:
    cfg = replace(tiny_config(tmp_path), pretrain=PretrainConfig(random_steps=40, entropy_steps=260))
    calls: list[int] = []

    def stop_after_first_episode() -> bool:
        calls.append(1)
        return False

    assert warm(cfg, stop_after_first_episode) is None and calls and not cache_ready(cfg)
    assert warm(cfg) is not None
    trainer = build_trainer(cfg, None)
    try:
        assert trainer.pretrain_cache is not None and trainer.pretrain_cache.load_into(trainer)
        # Where pre-training ended (at the episode end after its 300 steps): learning starts at once.
        assert 300 <= trainer.env_steps < 300 + 100
    finally:
        trainer.close()


def test_a_warm_that_gave_way_goes_on_from_where_it_stopped(tmp_path: Path) -> None:
    import torch

    base = replace(tiny_config(tmp_path), pretrain=PretrainConfig(random_steps=40, entropy_steps=260))
    cfg = replace(base, data_dir=str(tmp_path / "interrupted"), checkpoint_interval=10_000)
    steps: list[int] = []

    def give_way_at_100(p: Any) -> None:
        steps.append(p.env_steps)

    assert warm(cfg, lambda: not steps or steps[-1] < 100, give_way_at_100) is None
    stopped_at = steps[-1]
    assert 100 <= stopped_at < 300 and (partial_dir(cfg) / "checkpoint.pt").is_file()
    steps.clear()
    assert warm(cfg, on_progress=give_way_at_100) == pretrain_cache_path(cfg)
    assert min(steps) == stopped_at  # from where it stopped, not from scratch
    assert not partial_dir(cfg).exists()
    # The same state as a pre-training that never stopped.
    whole = replace(cfg, data_dir=str(tmp_path / "whole"))
    assert warm(whole) is not None
    a, b = (torch.load(pretrain_cache_path(c), weights_only=False) for c in (cfg, whole))
    assert a["env_steps"] == b["env_steps"]
    actor_a, actor_b = a["sac"]["actor"], b["sac"]["actor"]
    assert actor_a.keys() == actor_b.keys() and all(torch.equal(actor_a[k], actor_b[k]) for k in actor_a)


def test_ailp_pretrain_warms_the_services_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("WORKER_THREADS", "1")
    flags = ["--task", "point-reach", "--pretrain.random-steps", "40", "--pretrain.entropy-steps", "40",
             "--sac.hidden-sizes", "32", "32", "--sac.batch-size", "32"]  # fmt: skip
    assert main(["pretrain", *flags, "--seeds", "0-1"]) == 0
    assert main(["pretrain", *flags, "--seeds", "1,2"]) == 0
    out = capsys.readouterr()
    lines = out.out.splitlines()
    # Progress on stderr, with the time left (lines in a log; a bar on a terminal).
    assert "pretrain seed 0: 0 / 80 steps (random)" in out.err and "pretrain seed 0: done in" in out.err
    assert [('"cache": "ready"' in line, '"seed": ' + s in line) for line, s in zip(lines, "0112", strict=True)] == [
        (False, True),
        (False, True),
        (True, True),
        (False, True),
    ]
    # As the service's worker sees a run of those settings: the cache is its.
    from backend.learner.config import to_dict
    from backend.settings import Settings
    from backend.worker.worker import run_config_for_worker

    cfg = RunConfig(task="point-reach", pretrain=PretrainConfig(random_steps=40, entropy_steps=40),
                    sac=SACConfig(hidden_sizes=(32, 32), batch_size=32), data_dir="elsewhere")  # fmt: skip
    seen = run_config_for_worker(to_dict(cfg), Settings())
    assert all(cache_ready(replace(seen, seed=s)) for s in (0, 1, 2))
    # Flags name another cache folder: the cache goes there, not to DATA_DIR.
    other = tmp_path / "other"
    assert main(["pretrain", *flags, "--seeds", "3", "--data-dir", str(other), "--threads", "1"]) == 0
    warmed = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert warmed["cache"] == "warmed" and Path(warmed["path"]).parent.parent == other
    assert cache_ready(replace(seen, seed=3, data_dir=str(other))) and not cache_ready(replace(seen, seed=3))
    assert main(["pretrain", "--task", "point-reach", "--method", "sac"]) == 2
    assert "does not pre-train" in capsys.readouterr().err
    assert main(["pretrain", "--task", "point-reach", "--seeds", "4-2"]) == 2
    assert "--seeds" in capsys.readouterr().err
