"""Teaching data a new run starts from (``RunConfig.init_from``): the demonstrations and the
answered queries of an exported dataset, in the learner's own types. Whoever reads the dataset
(``backend/teaching_data/importing.py``) checks it whole first, so a run takes all of it or
none; the learner adopts it before its first step (``Algorithm.take_import``)."""

from __future__ import annotations

from dataclasses import dataclass

from backend.learner.feedback import Response
from backend.learner.trajectory import Trajectory

IMPORTED = "imported"
"""``Trajectory.meta`` key marking a trajectory the run did not roll out itself: it is never a
query candidate (its labels came with it)."""


@dataclass(frozen=True)
class ImportedAnswer:
    clips: tuple[int, ...]
    """Indices into ``ImportedFeedback.trajectories``, in the order the query showed them."""
    response: Response
    round: int = -1
    """Its query round in the exporting run (ratings compare within a round); -1 unknown."""


@dataclass(frozen=True)
class ImportedFeedback:
    source: str
    """What it was read from, in words (for the run's log)."""
    demonstrations: tuple[Trajectory, ...]
    trajectories: tuple[Trajectory, ...]
    """The trajectories the answers judge."""
    answers: tuple[ImportedAnswer, ...]
