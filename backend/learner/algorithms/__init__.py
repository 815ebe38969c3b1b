"""The learning methods, as plug-ins of the training loop: the registry keyed by method.

A new method is one class with its :class:`MethodInfo` added to ``ALGORITHMS``; the CLI's
``--method``, the API's schema and ``GET /api/methods``, and the UI's create form follow.
"""

from __future__ import annotations

from backend.learner.algorithms.ailp import AILP, AIRL
from backend.learner.algorithms.base import Algorithm, MethodInfo
from backend.learner.algorithms.pebble import PEBBLE, BCPebble, DrexPebble
from backend.learner.algorithms.reference import TrueRewardSAC
from backend.learner.config import Method

ALGORITHMS: dict[Method, type[Algorithm]] = {
    cls.info.method: cls for cls in (AILP, AIRL, PEBBLE, BCPebble, DrexPebble, TrueRewardSAC)
}
assert set(ALGORITHMS) == set(Method), "every Method has exactly one algorithm"


def method_info(method: Method) -> MethodInfo:
    return ALGORITHMS[method].info


__all__ = ["ALGORITHMS", "Algorithm", "MethodInfo", "method_info"]
