"""GET /api/runs/{id}/export: the run's policy, for the admin only."""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from backend.compose import build_trainer
from backend.learner.config import to_dict
from storage.db import transaction
from tests import factories as f
from tests.conftest import tiny_config


def test_the_admin_downloads_the_policy_a_run_learned(api: Any, tmp_path: Path) -> None:
    cfg = replace(tiny_config(tmp_path), steps=200)
    with transaction(api.factory) as s:
        owner = s.get(f.User, s.get(f.Run, api.ids["run"]).owner_id)  # type: ignore[union-attr]
        run = f.Run(name="taught", task=cfg.task, method=cfg.method.value, config=to_dict(cfg), owner_id=owner.id)
        s.add(run)
        s.flush()
        rid = run.id
    r = api.get(f"/api/runs/{rid}/export", params={"format": "policy"})
    assert r.status_code == 409 and "no checkpoint yet" in r.json()["detail"]  # nothing trained yet
    trainer = build_trainer(cfg, api.artifacts.run_dir(rid))
    trainer.train()
    r = api.get(f"/api/runs/{rid}/export", params={"format": "policy"})
    assert r.status_code == 200, r.text
    assert f"run-{rid}-point-reach-latest-policy.pt" in r.headers["content-disposition"]
    policy = torch.jit.load(io.BytesIO(r.content))
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(100, trainer.env.obs_dim)), dtype=torch.float32)
    with torch.no_grad():
        ours = trainer.sac.actor.mean_action(obs)
        np.testing.assert_allclose(policy.normalized(obs).numpy(), ours.numpy(), atol=1e-6)
    assert '"env_steps": ' in policy.metadata() and f"service run {rid}" in policy.metadata()
    best = api.get(f"/api/runs/{rid}/export", params={"format": "policy", "which": "best"})
    assert best.status_code == 200, best.text
    assert "best policy" in torch.jit.load(io.BytesIO(best.content)).metadata()
    assert api.get(f"/api/runs/{rid}/export", "teacher").status_code == 403
    r = api.get(f"/api/runs/{rid}/export", params={"format": "pickle"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "format"]
    assert api.get("/api/runs/99999/export").status_code == 404
