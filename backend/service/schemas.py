"""The API's request and response bodies (separate from the database models)."""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.learner.config import DemoKind, Method, PrefLoss, QuerySelection
from storage.models import QueryStatus, Role, RunControl, RunStatus


class TeacherLabel(enum.StrEnum):
    LEFT = "left"
    """The left (first) clip is better."""
    RIGHT = "right"
    """The right (second) clip is better."""
    EQUAL = "equal"
    SKIP = "skip"
    """Can't tell."""


LEARNER_LABEL = {TeacherLabel.LEFT: "first", TeacherLabel.RIGHT: "second", TeacherLabel.EQUAL: "equal",
                 TeacherLabel.SKIP: "skip"}  # fmt: skip
TEACHER_LABEL = {v: k for k, v in LEARNER_LABEL.items()}


class RunCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str | None = Field(None, max_length=200, description="Display name (default: task-method)")
    task: str = Field(description="Meta-World task (e.g. button-press), point-reach, or a Gymnasium id")
    method: Method = Method.AILP
    demos: int = Field(1, ge=0, le=100, description="Scripted demonstrations to start with")
    demo_kind: DemoKind = DemoKind.EXPERT
    prefs_per_round: int | None = Field(None, ge=0, le=1000, description="Preference queries per round")
    query_interval: int | None = Field(None, gt=0, description="Environment steps between query rounds")
    query_selection: QuerySelection | None = None
    alpha: float | None = Field(None, ge=0, description="Weight of the preference loss")
    pref_loss: PrefLoss | None = None
    steps: int = Field(300_000, gt=0, le=10_000_000, description="Learning budget in environment steps")
    seed: int = Field(0, ge=0)
    config: dict[str, Any] | None = Field(None, description="Any further RunConfig fields (nested tables)")


class FeedbackCounts(BaseModel):
    queries_pending: int
    queries_ready: int
    queries_leased: int
    queries_answered: int
    labels: dict[str, int]
    labels_used: int
    demonstrations: int


class RunOut(BaseModel):
    id: int
    name: str
    task: str
    method: str
    status: RunStatus
    control: RunControl | None
    phase: str
    env_steps: int
    learning_steps: int
    steps: int
    progress: float
    steps_per_second: float
    last_success: float | None
    error: str | None
    created_at: datetime
    updated_at: datetime
    heartbeat_at: datetime | None
    feedback: FeedbackCounts | None = None
    config: dict[str, Any] | None = None


class ClipOut(BaseModel):
    trajectory_id: int
    url: str
    """Signed, short-lived URL of the H.264 clip (supports HTTP range requests)."""
    length: int
    true_return: float | None = None
    """Only for oracle tokens."""
    success: bool | None = None
    """Only for oracle tokens."""


class QueryOut(BaseModel):
    id: int
    run_id: int
    round: int
    status: QueryStatus
    left: ClipOut
    right: ClipOut
    lease_expires_at: datetime | None


class QueryRewards(BaseModel):
    query_id: int
    left: list[float]
    right: list[float]


class QueueState(BaseModel):
    ready: int
    """Pairs ready to label now (visible to this teacher)."""
    rendering: int
    """Pairs asked by the learner whose clips are being rendered."""
    estimate_seconds: float | None
    """When the next pair should be ready, if one is being rendered."""


class NextQuery(BaseModel):
    query: QueryOut | None
    queue: QueueState


class AnswerIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    label: TeacherLabel
    time_taken_ms: int | None = Field(None, ge=0, le=86_400_000, description="Time from shown to answered")


class LabelOut(BaseModel):
    id: int
    query_id: int
    run_id: int
    label: TeacherLabel
    time_taken_ms: int | None
    created_at: datetime
    used: bool
    """The learner has taken it (it can no longer be undone)."""


class AnsweredNext(BaseModel):
    label: LabelOut
    next: NextQuery


class UndoIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    run_id: int | None = None


class DemonstrationOut(BaseModel):
    id: int
    run_id: int
    name: str
    length: int
    success: bool
    created_at: datetime
    used: bool


class MetricPoint(BaseModel):
    step: int
    env_steps: int
    value: float


class EvaluationClip(BaseModel):
    trajectory_id: int
    url: str
    env_steps: int
    success: bool


class MetricsOut(BaseModel):
    run_id: int
    series: dict[str, list[MetricPoint]]


class InviteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=120)
    role: Literal["teacher", "oracle"] = "teacher"


class InviteOut(BaseModel):
    user_id: int
    name: str
    role: Role
    run_id: int
    token: str
    """Shown once; only its hash is stored."""


class MeOut(BaseModel):
    id: int
    name: str
    role: Role
    run_ids: list[int] | None
    """Runs this token may teach; null for the admin (all)."""


class TaskOut(BaseModel):
    name: str
    family: str
    expert_return: float | None
