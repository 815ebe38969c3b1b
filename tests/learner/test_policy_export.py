"""The exported policy: TorchScript that a process with nothing of this project loads and runs,
giving the learner's own deterministic actions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from backend.learner.config import Precision, SACConfig
from backend.learner.policy_export import PolicyInfo, export_policy, load_policy
from backend.learner.sac import SAC

# Run in isolated mode (-I: no current folder, no PYTHONPATH) from an empty folder: only torch.
PLAIN = """
import json, sys, torch
obs = torch.tensor(json.loads(sys.stdin.read()), dtype=torch.float32)
policy = torch.jit.load(sys.argv[1])
out = {"actions": policy(obs).tolist(), "one": policy(obs[0]).tolist(), "meta": json.loads(policy.metadata()),
       "ours": sorted(m for m in sys.modules if m.split(".")[0] in ("backend", "storage", "teacher_ui"))}
print(json.dumps(out))
"""


@pytest.mark.parametrize("precision", [Precision.FLOAT32, Precision.BFLOAT16])
def test_a_plain_torch_process_gets_the_learners_actions(tmp_path: Path, precision: Precision) -> None:
    obs_dim, act_dim = 7, 3
    sac = SAC(obs_dim, act_dim, SACConfig(hidden_sizes=(64, 64, 64), precision=precision), torch.device("cpu"), seed=3)
    low, high = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 0.5])
    info = PolicyInfo(task="t", env_id="T-v0", obs_dim=obs_dim, action_low=low.tolist(), action_high=high.tolist(),
                      method="ailp", env_steps=123, source="test")  # fmt: skip
    path = export_policy(sac.actor, info, tmp_path / "policy.pt")
    obs = np.random.default_rng(0).normal(size=(100, obs_dim)) * 3
    with torch.no_grad():
        ours = sac.actor.mean_action(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    native = low + (ours + 1) * 0.5 * (high - low)
    empty = tmp_path / "elsewhere"
    empty.mkdir()
    res = subprocess.run([sys.executable, "-I", "-c", PLAIN, str(path)], input=json.dumps(obs.tolist()), cwd=empty,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["ours"] == []  # nothing of this project was imported
    np.testing.assert_allclose(np.array(out["actions"]), native, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.array(out["one"]), native[0], rtol=0, atol=1e-6)  # one observation, unbatched
    assert out["meta"]["task"] == "t" and out["meta"]["action_high"] == [1.0, 2.0, 0.5]
    assert ((np.array(out["actions"]) >= low) & (np.array(out["actions"]) <= high)).all()
    module, meta = load_policy(path)
    assert meta["env_steps"] == 123
    np.testing.assert_allclose(module.normalized(torch.as_tensor(obs, dtype=torch.float32)).numpy(), ours, atol=1e-6)


def test_a_file_that_is_not_a_policy_is_refused(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a policy")
    with pytest.raises(ValueError, match="not a TorchScript policy"):
        load_policy(junk)
    other = tmp_path / "other.pt"
    torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(other))
    with pytest.raises(ValueError, match="not a policy exported by ailp"):
        load_policy(other)
