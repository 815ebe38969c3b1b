"""Every registered method reads what its ``MethodInfo`` declares, and nothing else, in the
spirit of Gymnasium's ``check_env``: a short run with one section's settings changed must end
in a different state exactly when the method declares that section (and, for the feedback
settings and the teacher, when it asks for preferences; for the demonstrations, when it reads
them). Capabilities are checked against what the run did."""

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import torch

from backend.compose import build_trainer
from backend.learner.algorithms import ALGORITHMS
from backend.learner.config import Method, PebbleConfig, RunConfig
from backend.learner.trainer import Trainer
from tests.conftest import tiny_config

CHANGED: dict[str, dict[str, Any]] = {
    "ldre": {"lr": 3e-2, "hidden_sizes": (8,), "update_interval": 3, "action_clip": 0.9},
    "pebble": {"lr": 3e-2, "hidden_sizes": (8,), "poll_interval": 7},
    "bc": {"steps": 7, "lr": 1e-2},
    "drex": {"noise_levels": (0.0, 1.0), "rollouts_per_level": 1},
    "feedback": {"prefs_per_round": 2, "query_interval": 60},
}
"""For each section, settings that change a run that reads them."""


def _config(tmp: Path, method: Method) -> RunConfig:
    cfg = tiny_config(tmp, method=method, steps=240, eval=replace(tiny_config(tmp).eval, episodes=0))
    return replace(cfg, pebble=PebbleConfig(hidden_sizes=(16,), max_epochs=3), bc=replace(cfg.bc, steps=20))


def _fingerprint(tr: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in tr.sac.actor.parameters()] + [tr.replay.obs[: tr.replay.size].clone()]


def _run(cfg: RunConfig) -> Trainer:
    tr = build_trainer(cfg, None)
    tr.train()
    return tr


def _differs(a: Trainer, b: Trainer) -> bool:
    fa, fb = _fingerprint(a), _fingerprint(b)
    return len(fa) != len(fb) or any(x.shape != y.shape or not torch.equal(x, y) for x, y in zip(fa, fb, strict=True))


@pytest.mark.parametrize("method", list(Method), ids=[m.value for m in Method])
def test_a_method_reads_what_it_declares_and_nothing_else(tmp_path: Path, method: Method) -> None:
    info = ALGORITHMS[method].info
    base_cfg = _config(tmp_path, method)
    base = _run(base_cfg)
    for section, changes in CHANGED.items():
        cfg = replace(base_cfg, **{section: replace(getattr(base_cfg, section), **changes)})
        declared = info.uses_preferences if section == "feedback" else section in info.sections
        assert _differs(base, _run(cfg)) == declared, f"{info.label} and {section}: declared {declared}"
    if not info.behaviour_cloning:  # cloning needs a demonstration to start from
        no_demos = _run(replace(base_cfg, demos=0))
        assert _differs(base, no_demos) == info.uses_demonstrations, f"{info.label} and its demonstrations"
    # Capabilities against what the run did.
    assert (base.algo.labels() > 0) == info.uses_preferences
    pretrain_steps = base_cfg.pretrain.random_steps + base_cfg.pretrain.entropy_steps
    expected = pretrain_steps if info.entropy_pretraining else base_cfg.pretrain.random_steps
    assert base.pretrain_done_at is not None and base.pretrain_done_at >= expected
    assert base.pretrain_done_at < expected + 2 * 40  # ends at the first episode end after (40 steps each)
    assert hasattr(base.algo, "ensemble") == info.reward_ensemble
