"""The learning methods, as plug-ins of the training loop: the registry keyed by method.

A new method is one class with its :class:`MethodInfo` added to ``ALGORITHMS``; the CLI's
``--method``, the API's schema and ``GET /api/methods``, and the UI's create form follow.
"""

from __future__ import annotations

from backend.learner.algorithms.ailp import AILP, AIRL
from backend.learner.algorithms.base import Algorithm, DemoReading, MethodInfo, demonstration_refusal
from backend.learner.algorithms.pebble import PEBBLE, BCPebble, DrexPebble
from backend.learner.algorithms.reference import TrueRewardSAC
from backend.learner.config import Method, RunConfig

ALGORITHMS: dict[Method, type[Algorithm]] = {
    cls.info.method: cls for cls in (AILP, AIRL, PEBBLE, BCPebble, DrexPebble, TrueRewardSAC)
}
assert set(ALGORITHMS) == set(Method), "every Method has exactly one algorithm"


def method_info(method: Method) -> MethodInfo:
    return ALGORITHMS[method].info


def pretrain_length(cfg: RunConfig) -> int:
    """Environment steps of a run's pre-training (``MethodInfo.pretrain_steps``)."""
    return method_info(cfg.method).pretrain_steps(cfg.pretrain)


def shares_pretraining(cfg: RunConfig) -> bool:
    """The run's pre-training is cached and shared with every run of the same task, seed and
    settings (its method pre-trains on state entropy, as the paper's do)."""
    return cfg.pretrain.cache and method_info(cfg.method).entropy_pretraining


__all__ = [
    "ALGORITHMS",
    "Algorithm",
    "DemoReading",
    "MethodInfo",
    "demonstration_refusal",
    "method_info",
    "pretrain_length",
    "shares_pretraining",
]
