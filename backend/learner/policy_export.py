"""The trained policy on its own: SAC's actor as a TorchScript file that runs with plain
``torch.jit.load(path)(obs)``, with no import of this project.

The file holds the deterministic policy (tanh of the Gaussian's mean, what evaluation runs),
computed exactly as the learner computes it (the same layers and the same ``compute_dtype``
casts, so its actions are the learner's), and the rescaling from the learner's [-1, 1]
actions to the environment's own bounds. Its metadata (task, spaces, where it came from) is a
JSON extra file, ``policy.json``, and the module's ``metadata()`` method returns it too.
"""

# No ``from __future__ import annotations``: TorchScript reads this module's annotations.
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from backend.learner.networks import SquashedGaussianActor

POLICY_FORMAT = 1
"""Version of the exported file's layout and metadata."""
METADATA_NAME = "policy.json"


@dataclass(frozen=True)
class PolicyInfo:
    """What the file says about itself."""

    task: str
    """The task id it was trained on (this project's name, e.g. ``button-press``)."""
    env_id: str
    """The environment's own id, e.g. ``button-press-v3`` (Meta-World) or a Gymnasium id."""
    obs_dim: int
    action_low: Sequence[float]
    """The environment's action bounds: what ``forward`` returns lies within them."""
    action_high: Sequence[float]
    method: str
    env_steps: int
    """Environment steps of the learner when the weights were taken."""
    source: str
    """Where the weights came from: a run folder or a service run."""

    def to_json(self) -> str:
        return json.dumps({"format": POLICY_FORMAT, **self.__dict__,
                           "action_low": list(self.action_low), "action_high": list(self.action_high)})  # fmt: skip


class DeterministicPolicy(nn.Module):
    """obs (obs_dim,) or (batch, obs_dim), float32 -> the action in the environment's bounds."""

    low: torch.Tensor
    high: torch.Tensor

    def __init__(self, actor: SquashedGaussianActor, info: PolicyInfo) -> None:
        super().__init__()
        linears = [m for m in actor.trunk if isinstance(m, nn.Linear)]
        self.layers = nn.ModuleList([nn.Linear(m.in_features, m.out_features) for m in linears])
        for mine, theirs in zip(self.layers, linears, strict=True):
            mine.load_state_dict(theirs.state_dict())
        self.act_dim = len(info.action_low)
        self.obs_dim = int(info.obs_dim)
        self.compute_dtype = actor.compute_dtype
        self.register_buffer("low", torch.tensor(list(info.action_low), dtype=torch.float32))
        self.register_buffer("high", torch.tensor(list(info.action_high), dtype=torch.float32))
        self.info = info.to_json()
        self.requires_grad_(False)

    @torch.jit.export
    def normalized(self, obs: torch.Tensor) -> torch.Tensor:
        """The action in [-1, 1], as this project's environments take it."""
        x = obs.to(torch.float32)
        # As SquashedGaussianActor._head: the first and the last layer in float32, the products
        # between the hidden layers in compute_dtype.
        n = len(self.layers)
        for i, layer in enumerate(self.layers):
            if i == 0:
                x = F.relu(layer(x)).to(self.compute_dtype)
            elif i < n - 1:
                w, b = layer.weight, layer.bias  # a Linear's (mypy sees a ModuleList's items as Module)
                x = F.relu(F.linear(x, w.to(self.compute_dtype), b.to(self.compute_dtype)))  # type: ignore[arg-type]
            else:
                x = F.linear(x.float(), layer.weight, layer.bias)  # type: ignore[arg-type]
        return torch.tanh(x[..., : self.act_dim])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        a = self.normalized(obs)
        return self.low + (a + 1.0) * 0.5 * (self.high - self.low)

    @torch.jit.export
    def metadata(self) -> str:
        return self.info


def export_policy(actor: SquashedGaussianActor, info: PolicyInfo, out: Path) -> Path:
    """Writes the scripted policy; returns its path."""
    module = torch.jit.script(DeterministicPolicy(actor, info).eval())
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    torch.jit.save(module, str(tmp), _extra_files={METADATA_NAME: info.to_json()})
    tmp.replace(out)
    return out


def load_policy(path: Path) -> tuple[Any, dict[str, Any]]:
    """The scripted module and its metadata; ValueError for a file that is not an export."""
    extra = {METADATA_NAME: ""}
    try:
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except (RuntimeError, OSError) as exc:
        raise ValueError(f"{path} is not a TorchScript policy: {str(exc).splitlines()[0]}") from None
    try:
        meta = json.loads(extra[METADATA_NAME])
    except json.JSONDecodeError:
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise ValueError(f"{path} is TorchScript but not a policy exported by ailp (no {METADATA_NAME})")
    return module, meta
