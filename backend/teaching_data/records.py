"""The one shape of a teaching dataset, whatever it is read from or written to.

A source yields its episodes one at a time (an export of a long run never holds every array at
once) and its answered queries, whose clips are named by the episodes' indices in the export.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Protocol

from backend.learner.config import FeedbackKind
from backend.learner.feedback import Response
from backend.learner.trajectory import Trajectory

DATASET_VERSION = 1
"""Version of the exported layout (tables, columns), written into every export's card."""


class EpisodeSource(enum.StrEnum):
    """Where an episode came from."""

    LEARNER = "learner"
    """One of the learner's own rollouts (what queries show)."""
    EVALUATION = "evaluation"
    """A rollout of an evaluation (the dashboard's clip)."""
    SCRIPTED_EXPERT = "scripted-expert"
    """A demonstration of the task's scripted expert (``RunConfig.demos``)."""
    UPLOADED = "uploaded"
    """A demonstration uploaded as a file."""
    TELEOPERATED = "teleoperated"
    """A demonstration recorded in ``ailp teleop``."""

    @property
    def is_demonstration(self) -> bool:
        return self in (EpisodeSource.SCRIPTED_EXPERT, EpisodeSource.UPLOADED, EpisodeSource.TELEOPERATED)


@dataclass(frozen=True)
class EpisodeInfo:
    """What a table row says of an episode, without its arrays."""

    index: int
    """Its index in the export (0, 1, ...): what ``queries`` name clips by."""
    source: EpisodeSource
    source_id: int
    """Its id where it came from: the service's trajectory or demonstration id, or the learner's
    trajectory-store id (-1 where it had none)."""
    length: int
    success: bool
    true_return: float | None
    """The task's return; None where the task has no reward of its own."""
    seed: int | None = None
    """The seed of the run whose environment produced it (a layout is re-drawn each reset, so the
    ``context`` says which one it was)."""
    teacher: str | None = None
    """For a demonstration a teacher gave: who (a pseudonym)."""
    env_steps: int | None = None
    """The run's environment step when it ended (the learner's rollouts)."""
    used: bool | None = None
    """For a demonstration: whether the learner took it."""


@dataclass(frozen=True)
class Episode:
    info: EpisodeInfo
    trajectory: Trajectory


@dataclass(frozen=True)
class AnsweredQuery:
    query_id: int
    run: str
    """The run that asked it (``run-ID`` in the service, the folder's name otherwise)."""
    episodes: tuple[int, ...]
    """The clips' episode indices, in the order shown (left to right)."""
    kind: FeedbackKind
    response: Response
    teacher: str
    """A pseudonymous id (never a token, never a name)."""
    round: int = -1
    """The query round it belongs to (ratings compare across one round); -1 unknown."""
    created_at: datetime | None = None
    answered_at: datetime | None = None
    response_time_ms: int | None = None
    used: bool = True
    """Whether the learner took the response (an undone one is not exported at all)."""
    oracle: Response | None = None
    """What the oracle (the true return, noiselessly) would have answered."""
    gold: bool = False
    """A gold query (``learner/gold.py``): it measured the teacher, and a run that starts from
    this dataset does not train on it."""


@dataclass(frozen=True)
class DatasetInfo:
    task: str
    env_id: str
    method: str
    obs_dim: int
    act_dim: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    """The environment's own action bounds (the exported actions are in [-1, 1])."""
    source: str
    """What it was exported from, in words."""
    name: str
    """The run's name."""
    config: dict[str, Any] = field(default_factory=dict)
    """The run's ``RunConfig`` as a dict."""
    licence: str = "unspecified"
    fps: int = 30
    """Frames per second of the clips (and of LeRobot's timestamps)."""


class TeachingData(Protocol):
    """A run's teaching dataset, as every exporter reads it."""

    @property
    def info(self) -> DatasetInfo: ...

    def episode_infos(self) -> list[EpisodeInfo]:
        """Every episode's row, in index order (cheap: no arrays)."""
        ...

    def episodes(self) -> Iterator[Episode]:
        """Every episode with its arrays, in index order, loaded one at a time."""
        ...

    def queries(self) -> list[AnsweredQuery]:
        """Every answered query that stands (undone ones are left out)."""
        ...

    def clip_of(self, index: int) -> str | None:
        """The rendered clip (an MP4 file path) of an episode, where one exists."""
        ...
