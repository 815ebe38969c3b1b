"""The database schema (SQLAlchemy 2.0). Arrays, physics states, clips and checkpoints live in
the artifact store on disk; rows hold their metadata and relative paths.

Generations (``gen``): the training worker numbers the learner's checkpoints. A label or a
demonstration records the generation in which the learner took it (``used_gen``), a query the
generation in which it was asked. When a run resumes from the checkpoint of generation G, every
row with a generation > G describes work the checkpoint does not contain, so it is handed to the
learner again: that is how a killed worker loses no acknowledged feedback.
"""

from __future__ import annotations

import enum
from datetime import UTC, datetime
from typing import Any, ClassVar

from sqlalchemy import JSON, DateTime, Enum, Float, ForeignKey, Index, Integer, String, Text, TypeDecorator, false
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite drops the zone otherwise)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("naive datetime")
        return value.astimezone(UTC) if value is not None else None

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value


class Role(enum.StrEnum):
    ADMIN = "admin"
    """Creates runs, invites teachers, sees everything but single clips' true returns (the
    Teachers card shows what they add up to: each teacher's agreement with the oracle, fitted
    noise and gold score)."""
    TEACHER = "teacher"
    """Answers the queries of the runs they were invited to."""
    ORACLE = "oracle"
    """A teacher that may also read true returns (simulated teachers, benchmarks)."""


class RunStatus(enum.StrEnum):
    QUEUED = "queued"
    """Waiting for a worker (new, or resumed after a pause)."""
    RUNNING = "running"
    PAUSING = "pausing"
    """Pause requested; the worker checkpoints after its current step, then it is paused."""
    PAUSED = "paused"
    """Checkpointed and released; ``resume`` queues it again."""
    STOPPING = "stopping"
    """Stop requested; the worker checkpoints after its current step, then it is stopped."""
    COMPLETED = "completed"
    STOPPED = "stopped"
    FAILED = "failed"
    """Only a bad configuration or a bug ends a run so; nothing a teacher sends can."""


TERMINAL_STATUSES = (RunStatus.COMPLETED, RunStatus.STOPPED, RunStatus.FAILED)

PREFERENCE_KIND = "preference"
"""``queries.kind`` of a two-clip preference (the learner's ``FeedbackKind.PREFERENCE``)."""


class QueryStatus(enum.StrEnum):
    PENDING = "pending"
    LEASED = "leased"
    ANSWERED = "answered"
    EXPIRED = "expired"
    """Its run ended before anyone answered it."""


class ClipStatus(enum.StrEnum):
    NONE = "none"
    """No clip needed (not queried)."""
    PENDING = "pending"
    RENDERING = "rendering"
    READY = "ready"
    FAILED = "failed"


class TrajectoryKind(enum.StrEnum):
    ROLLOUT = "rollout"
    EVALUATION = "evaluation"


def _enum(cls: type[enum.Enum]) -> Enum:
    # Stored as plain strings (no native ENUM type), so adding a member needs no migration.
    return Enum(cls, native_enum=False, length=16, values_callable=lambda e: [m.value for m in e])


class Base(DeclarativeBase):
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict[str, Any]: JSON, datetime: UTCDateTime}


class User(Base):
    __tablename__ = "users"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(120))
    role: Mapped[Role] = mapped_column(_enum(Role))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Token(Base):
    """A bearer token; only its SHA-256 is stored (tokens are 256-bit random, so no salt)."""

    __tablename__ = "tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    prefix: Mapped[str] = mapped_column(String(12))
    """The first characters, to tell tokens apart in listings."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(default=None)
    expires_at: Mapped[datetime | None] = mapped_column(default=None)
    """A session token's end (a tele-operation session's); None: valid until revoked."""
    run_id: Mapped[int | None] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), default=None)
    """A session token sees this one run, with a teacher's rights whatever its user's role."""


class RunAccess(Base):
    """A teacher's invitation to one run."""

    __tablename__ = "run_access"
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(default=None)
    """Withdrawn: the teacher no longer sees the run; the row keeps their place in its record."""
    held_at: Mapped[datetime | None] = mapped_column(default=None)
    """Their accuracy on gold queries fell below the run's gate: their labels from then on are
    held back from the learner until the admin releases them (or drops them)."""
    hold_released_at: Mapped[datetime | None] = mapped_column(default=None)
    """The admin released the hold: held labels go to the learner, and the gate no longer applies."""


class Run(Base):
    __tablename__ = "runs"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    task: Mapped[str] = mapped_column(String(100))
    method: Mapped[str] = mapped_column(String(16))
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The full learner RunConfig as a dict."""
    status: Mapped[RunStatus] = mapped_column(_enum(RunStatus), default=RunStatus.QUEUED, index=True)
    """Moved only by ``storage.run_states``."""
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    worker_id: Mapped[str | None] = mapped_column(String(120), default=None)
    epoch: Mapped[int] = mapped_column(Integer, default=0)
    """Incremented at every claim: a worker whose epoch is stale must let the run go."""
    heartbeat_at: Mapped[datetime | None] = mapped_column(default=None)
    env_steps: Mapped[int] = mapped_column(Integer, default=0)
    learning_steps: Mapped[int] = mapped_column(Integer, default=0)
    phase: Mapped[str] = mapped_column(String(16), default="queued")
    steps_per_second: Mapped[float] = mapped_column(Float, default=0.0)
    last_success: Mapped[float | None] = mapped_column(Float, default=None)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    instructions: Mapped[str | None] = mapped_column(Text, default=None)
    """What "better" means for this run, in the admin's words; None: the task's sentence."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow, onupdate=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)


class TrajectoryRecord(Base):
    __tablename__ = "trajectories"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[TrajectoryKind] = mapped_column(_enum(TrajectoryKind), default=TrajectoryKind.ROLLOUT)
    length: Mapped[int] = mapped_column(Integer)
    true_return: Mapped[float] = mapped_column(Float)
    """Visible to oracle tokens only."""
    success: Mapped[bool]
    env_steps: Mapped[int] = mapped_column(Integer, default=0)
    """The run's environment step when the trajectory ended."""
    array_path: Mapped[str] = mapped_column(String(300))
    clip_path: Mapped[str | None] = mapped_column(String(300), default=None)
    clip_status: Mapped[ClipStatus] = mapped_column(_enum(ClipStatus), default=ClipStatus.NONE)
    clip_claimed_at: Mapped[datetime | None] = mapped_column(default=None)
    clip_error: Mapped[str | None] = mapped_column(Text, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (Index("ix_trajectories_clip_status", "clip_status"),)


class QueryRecord(Base):
    __tablename__ = "queries"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16), default=PREFERENCE_KIND)
    """What the teacher is asked: a ``FeedbackKind`` of the learner (preference, ranking, rating)."""
    items: Mapped[list[QueryItem]] = relationship(
        order_by="QueryItem.position", lazy="selectin", cascade="all, delete-orphan", passive_deletes=True
    )
    """The clips, in the order they are shown."""
    learner_qid: Mapped[int | None] = mapped_column(Integer, default=None)
    """The learner's id for this query; NULL once the learner state that asked it was lost."""
    gen: Mapped[int] = mapped_column(Integer, default=0)
    round: Mapped[int] = mapped_column(Integer, default=0)
    priority: Mapped[int] = mapped_column(Integer, default=0)
    """Higher first: later rounds outrank earlier ones, the selector's order within a round."""
    status: Mapped[QueryStatus] = mapped_column(_enum(QueryStatus), default=QueryStatus.PENDING)
    ready: Mapped[bool] = mapped_column(default=False)
    """Every clip is rendered."""
    leased_to: Mapped[int | None] = mapped_column(ForeignKey("users.id"), default=None)
    lease_expires_at: Mapped[datetime | None] = mapped_column(default=None)
    shown_at: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    answered_at: Mapped[datetime | None] = mapped_column(default=None)
    gold: Mapped[bool] = mapped_column(default=False, server_default=false())
    """A gold query (the learner's ``gold.py``): its answer measures the teacher. Never shown
    to a teacher as such."""
    explanation: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    """Why the learner asked it (the learner's ``explanation_to_json``): its reward per step of
    each clip, its predicted answer, the selection rule and score. Made when asked."""

    __table_args__ = (
        Index("ix_queries_queue", "run_id", "status", "ready", "priority"),
        Index("ix_queries_holder", "leased_to", "status"),
    )


class QueryItem(Base):
    """One clip of a query: its trajectory and its place (0 = first, left) in the query."""

    __tablename__ = "query_items"
    query_id: Mapped[int] = mapped_column(ForeignKey("queries.id", ondelete="CASCADE"), primary_key=True)
    position: Mapped[int] = mapped_column(Integer, primary_key=True)
    trajectory_id: Mapped[int] = mapped_column(ForeignKey("trajectories.id"), index=True)


class LabelRecord(Base):
    """A teacher's response to a query (a preference, a ranking, a rating or can't tell)."""

    __tablename__ = "labels"
    id: Mapped[int] = mapped_column(primary_key=True)
    query_id: Mapped[int] = mapped_column(ForeignKey("queries.id", ondelete="CASCADE"), index=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    response: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The response as the learner's ``response_to_json`` writes it, e.g.
    ``{"kind": "preference", "choice": "first"}`` or ``{"kind": "cant_tell"}``."""
    response_version: Mapped[int] = mapped_column(Integer)
    """The learner's ``RESPONSE_VERSION`` the response was written in."""
    time_taken_ms: Mapped[int | None] = mapped_column(Integer, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    used_gen: Mapped[int | None] = mapped_column(Integer, default=None)
    """Generation in which the learner took this label; NULL while unused (undo is allowed)."""
    retracted_at: Mapped[datetime | None] = mapped_column(default=None)
    """Set by undo; a retracted label is kept for the record but never used."""
    dropped_at: Mapped[datetime | None] = mapped_column(default=None)
    """Held back (its teacher failed the gold gate) and dropped by the admin: it stays in the
    record (the teacher's statistics) but never goes to the learner."""


class DemonstrationRecord(Base):
    __tablename__ = "demonstrations"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"))
    name: Mapped[str] = mapped_column(String(200), default="")
    length: Mapped[int] = mapped_column(Integer)
    true_return: Mapped[float] = mapped_column(Float)
    success: Mapped[bool]
    array_path: Mapped[str] = mapped_column(String(300))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    used_gen: Mapped[int | None] = mapped_column(Integer, default=None)
    rejected_at: Mapped[datetime | None] = mapped_column(default=None)
    """Set when the learner could not use the file (quarantined; the run goes on)."""
    rejected_reason: Mapped[str | None] = mapped_column(Text, default=None)


class CheckpointRecord(Base):
    __tablename__ = "checkpoints"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    path: Mapped[str] = mapped_column(String(300))
    gen: Mapped[int] = mapped_column(Integer)
    env_steps: Mapped[int] = mapped_column(Integer)
    learning_steps: Mapped[int] = mapped_column(Integer)
    worker_id: Mapped[str] = mapped_column(String(120))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class MetricRecord(Base):
    """One scalar of one metrics record (long format: cheap to query one series)."""

    __tablename__ = "metrics"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(80))
    env_steps: Mapped[int] = mapped_column(Integer)
    step: Mapped[int] = mapped_column(Integer)
    """Learning steps (pre-training excluded)."""
    value: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (Index("ix_metrics_series", "run_id", "name", "env_steps"),)


class EventRecord(Base):
    """The run's event stream (status changes, progress, feedback), read by the SSE endpoint."""

    __tablename__ = "events"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(40))
    payload: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (Index("ix_events_run", "run_id", "id"),)
