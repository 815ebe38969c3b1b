"""The API's request and response bodies (separate from the database models)."""

from __future__ import annotations

import enum
from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, create_model

from backend.envs import TASKS_WITH_EXPERT, available_tasks
from backend.learner.algorithms import ALGORITHMS
from backend.learner.config import COMMON_FIELDS, FeedbackKind, Method, QuerySelection, RunConfig, pydantic_bounds
from backend.learner.config_schema import ConfigField, config_json_schema, leaf_fields
from backend.learner.feedback import RATING_SCALE, Choice
from backend.teaching_data.upload import DATASET_ID_PATTERN
from storage.models import QueryStatus, Role, RunStatus
from storage.run_states import RunAction


class Body(BaseModel):
    """A request body: unknown fields, NaN and Infinity are refused (422)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def _json_integer(value: object) -> object:
    if isinstance(value, bool | str):
        raise ValueError("must be a JSON integer")
    return value


JSON_INTEGER = BeforeValidator(_json_integer)
PLAIN_TEXT = r"^[^\u0000-\u001f\u007f]*$"
"""No control characters (PostgreSQL cannot store NUL; none belongs in a name)."""
Int = Annotated[int, JSON_INTEGER]
"""A JSON integer (512 or 512.0, as JSON Schema has it): not true (-> 1), not "3", not 2.5."""
Float = Annotated[float, Strict()]
"""A JSON number: not true (-> 1.0)."""


ClipPosition = Annotated[int, Field(ge=0, le=5), JSON_INTEGER]
"""A clip's place in its query: 0 is the first (left) one."""


class PreferenceIn(Body):
    """The better of the query's two clips, or equal."""

    kind: Literal["preference"]
    choice: Choice
    """first (left), second (right) or equal."""


class RankingIn(Body):
    """The query's clips from best to worst: a list of tiers, each a list of clip positions;
    the clips of one tier are tied. Every clip appears once."""

    kind: Literal["ranking"]
    order: Annotated[
        list[Annotated[list[ClipPosition], Field(min_length=1, max_length=6)]], Field(min_length=1, max_length=6)
    ]


class RatingIn(Body):
    """A score per clip, in the query's order, on the scale of ``RATING_SCALE``."""

    kind: Literal["rating"]
    scores: Annotated[
        list[Annotated[int, Field(ge=1, le=len(RATING_SCALE)), JSON_INTEGER]], Field(min_length=2, max_length=6)
    ]


class CantTellIn(Body):
    """The teacher cannot tell (any kind of query)."""

    kind: Literal["cant_tell"]


ResponseIn = Annotated[PreferenceIn | RankingIn | RatingIn | CantTellIn, Field(discriminator="kind")]
"""A teacher's response, as the learner reads it (``backend/learner/feedback.py``): the same
JSON is stored, sent back in ``LabelOut`` and in the event stream."""


SERVER_OWNED_FIELDS = ("demo_file", "init_from", "data_dir", "threads", "device", "teacher")
"""Config fields the service decides: paths and resources of the worker machines, the teacher
(the service's teachers are the people and oracles invited to the run), and where a run starts
from (RunCreate's ``init_from`` names a run of the service, never a path)."""
TOP_LEVEL_FIELDS = {short: path for path, short in COMMON_FIELDS.items() if path not in SERVER_OWNED_FIELDS}
"""RunCreate's top-level fields (the common ones) -> the RunConfig field each one sets."""
TOP_LEVEL_OF = {path: name for name, path in TOP_LEVEL_FIELDS.items()}
"""RunConfig field -> the RunCreate field that sets it."""
NOT_IN_CONFIG = frozenset(TOP_LEVEL_FIELDS.values()) | frozenset(SERVER_OWNED_FIELDS)
"""RunConfig fields that RunCreate.config may not hold."""


def _task_enum(schema: dict[str, Any]) -> None:
    # A callable, so that the environments are probed when the schema is asked for, not at import.
    schema["enum"] = list(available_tasks())


def _config_schema(schema: dict[str, Any]) -> None:
    schema.clear()
    schema.update(
        anyOf=[config_json_schema(RunConfig, NOT_IN_CONFIG), {"type": "null"}],
        description="Any further RunConfig field (backend/learner/config.py), as nested tables",
    )


def _methods(pred: Any) -> list[str]:
    return [m.value for m, cls in ALGORITHMS.items() if pred(cls.info)]


def _run_rules(schema: dict[str, Any]) -> None:
    """What ``check_config`` refuses beyond single fields, so that the schema accepts exactly
    what the service does."""
    no_expert = {"task": {"not": {"enum": list(TASKS_WITH_EXPERT)}}}
    with_demos = _methods(lambda i: i.uses_demonstrations)
    cloning = _methods(lambda i: i.behaviour_cloning)
    ensembles = _methods(lambda i: i.reward_ensemble)
    schema["allOf"] = [
        {   # A run starts from one dataset at most: another run's, or an upload.
            "not": {"properties": {"init_from": {"type": "integer"}, "init_from_dataset": {"type": "string"}},
                    "required": ["init_from", "init_from_dataset"]},
        },
        {   # A preference compares two clips (the default kind, so also when no kind is given).
            "if": {"properties": {"feedback_kind": {"const": FeedbackKind.PREFERENCE.value}}},
            "then": {"properties": {"clips_per_query": {"const": 2}}},
        },
        {   # Only tasks with a scripted expert can start from generated demonstrations.
            "if": {"properties": {**no_expert, "method": {"enum": with_demos}}, "required": ["task"]},
            "then": {"properties": {"demos": {"const": 0}}, "required": ["demos"]},
        },
        {   # A behaviour-cloning method needs demonstrations before its first step.
            "if": {"properties": {"method": {"enum": cloning}}, "required": ["method"]},
            "then": {"properties": {"demos": {"minimum": 1}, "task": {"enum": list(TASKS_WITH_EXPERT)}}},
        },
        {   # Disagreement needs an ensemble of two or more reward networks.
            "if": {"properties": {"query_selection": {"const": QuerySelection.DISAGREEMENT.value}},
                   "required": ["query_selection"]},
            "then": {
                "properties": {
                    "method": {"enum": ensembles},
                    "config": {"anyOf": [{"type": "null"}, {"properties": {"pebble": {
                        "properties": {"ensemble_size": {"minimum": 2}}}}}]},
                },
                "required": ["method"],
            },
        },
    ]  # fmt: skip


CHOSEN_BY_SERVER = {
    "seed": "Leave it out for a seed whose pre-training is ready (a warm start: the first pair in seconds)."
}
"""Top-level settings the server chooses when a request leaves them out (default null)."""


def _chosen_help(f: ConfigField) -> str:
    return f"{f.help.rstrip('.')}. {CHOSEN_BY_SERVER[f.path]}"


def _top_level_field(f: ConfigField) -> tuple[Any, Any]:
    """The pydantic type and Field of a RunConfig field at RunCreate's top level, with its range
    and documentation from the dataclass."""
    tp = f.type
    bounds = pydantic_bounds(f.field)
    if f.path in CHOSEN_BY_SERVER:
        assert tp is int
        return Annotated[int, Field(**bounds), JSON_INTEGER] | None, Field(None, description=_chosen_help(f))
    if f.path == "task":
        return str, Field(max_length=100, description=f.help, json_schema_extra=_task_enum)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return tp, Field(tp(f.default), description=f.help)
    if tp is bool:
        return Annotated[bool, Strict()], Field(f.default, description=f.help)
    if tp is int:
        return Annotated[int, Field(**bounds), JSON_INTEGER], Field(f.default, description=f.help)
    if tp is float:
        return Annotated[Float, Field(**bounds)], Field(f.default, description=f.help)
    raise TypeError(f"{f.path}: no top-level API field for {tp!r}")


_COMMON = {f.path: f for f in leaf_fields(RunConfig)}
if TYPE_CHECKING:
    _RunCreateBase = Body
else:
    _RunCreateBase = create_model(
        "_RunCreateBase",
        __base__=Body,
        **{name: _top_level_field(_COMMON[path]) for name, path in TOP_LEVEL_FIELDS.items()},
    )


class RunCreate(_RunCreateBase):
    """A new run: the common settings at the top level (from RunConfig's fields: one
    definition of each default and range; the learner checks them again), any other in
    ``config``."""

    name: str | None = Field(
        None, max_length=200, pattern=PLAIN_TEXT, description="Display name (default: task-method)"
    )
    instructions: str | None = Field(
        None,
        min_length=1,
        max_length=500,
        pattern=PLAIN_TEXT,
        description="What 'better' means for this run, shown to its teachers (default: the task's sentence)",
    )
    init_from: Annotated[int, Field(ge=1, le=2**31 - 1), JSON_INTEGER] | None = Field(
        None,
        description="A run of this service, of the same task, to start from: its demonstrations and answered "
        "queries are the new run's at step 0 (RunConfig.init_from)",
    )
    init_from_dataset: str | None = Field(
        None,
        pattern=DATASET_ID_PATTERN,
        description="Or a dataset uploaded to POST /api/datasets, of the same task, to start from",
    )
    config: dict[str, Any] | None = Field(None, json_schema_extra=_config_schema)

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, json_schema_extra=_run_rules)


class FeedbackCounts(BaseModel):
    queries_pending: int
    queries_ready: int
    queries_leased: int
    queries_answered: int
    labels: dict[str, int]
    """Live responses by what they say: first, second, equal (preferences), ranking, rating,
    cant_tell."""
    labels_used: int
    demonstrations: int
    demonstrations_rejected: int
    """Uploaded demonstrations the learner could not use (see the run's demonstrations)."""
    demonstrations_at_start: int
    """Demonstrations the run started with (generated by the scripted expert, or from its
    demo file), besides the uploads: the learner's count (``feedback/demonstrations``) is both."""


class RunOut(BaseModel):
    id: int
    name: str
    task: str
    method: str
    status: RunStatus
    actions: list[RunAction]
    """What the admin may ask of the run in this status (storage.run_states)."""
    phase: str
    instructions: str
    """What "better" means for this run: the admin's words, or the task's sentence."""
    phase_label: str
    """pre-training (reward-free, before the first pairs) or learning."""
    phase_done: int
    """Steps of that phase done: environment steps of pre-training, or learning steps."""
    phase_planned: int
    seconds_left: float | None
    """Estimated time to the phase's end from the worker's recent speed; null when the run is
    not running or its speed is unknown."""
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
    demonstrations_refused: str | None = None
    """Why a demonstration given now would never be read by this run's method (uploads and
    tele-operation are then refused with 409); null while one would be."""
    feedback: FeedbackCounts | None = None
    config: dict[str, Any] | None = None


RUNS_PAGE = 50
"""Runs per page of ``GET /api/runs`` unless the caller asks for another size."""


class RunPage(BaseModel):
    """A page of runs, newest first."""

    runs: list[RunOut]
    next_before: int | None
    """Pass as ``before`` for the next page; null on the last page."""


class ClipOut(BaseModel):
    trajectory_id: int
    url: str
    """Signed, short-lived URL of the H.264 clip (supports HTTP range requests), as a path on
    this API (never a host taken from the request)."""
    length: int
    true_return: float | None = None
    """Only for oracle tokens."""
    success: bool | None = None
    """Only for oracle tokens."""


class ExplanationOut(BaseModel):
    """Why the learner asked this query, as it stood when it asked (stored with the query)."""

    rewards: list[list[float]]
    """Per clip, in order: the learner's reward at each step (AILP, AIRL: -phi(s, a); the
    PEBBLE family: the ensemble's mean), thinned evenly to at most 500 points."""
    spread: list[list[float]] | None
    """Per clip: the ensemble members' standard deviation at each step; null for one model."""
    p_first: float | None
    """A pair: the learner's predicted probability that the first (left) clip is better."""
    order: list[int]
    """Clip positions from the learner's predicted best to worst."""
    selection: str
    """The rule that chose it: entropy, disagreement or uniform."""
    score: float | None
    """Its value under that rule (entropy in nats, or the std of P, over its pairs)."""


class QueryOut(BaseModel):
    id: int
    run_id: int
    round: int
    status: QueryStatus
    kind: FeedbackKind
    """What the teacher is asked: a preference between the two clips, a ranking or a rating."""
    clips: list[ClipOut]
    """The clips, in order (left to right; 0 is the first)."""
    rating_scale: list[str]
    """The names of the rating scores, worst (1) first."""
    lease_expires_at: datetime | None
    explanation: ExplanationOut | None = None
    """Why the learner asked it: for admins always, for teachers only where the run sets
    ``feedback.show_prediction`` (seeing the learner's guess can bias a teacher); null before
    the learner made one (queries of older runs)."""


class QueryRewards(BaseModel):
    query_id: int
    clips: list[list[float]]
    """Per clip, in the query's order, its per-step true rewards."""


class QueueState(BaseModel):
    ready: int
    """Pairs ready to label now (visible to this teacher)."""
    rendering: int
    """Pairs asked by the learner whose clips are not rendered yet."""
    rendering_now: int
    """Clips of those pairs that a renderer is making right now (0 with pairs waiting: no worker
    is rendering them)."""
    estimate_seconds: float | None
    """When the next pair should be ready, if one is being rendered."""


class LabelProgress(BaseModel):
    """The calling teacher's counts, from the server (they survive a reload and an undo)."""

    labels: int
    """The caller's labels on the runs asked about, less those undone."""
    round: int | None
    """The run's latest round of pairs; null when no single run is in question or none was asked."""
    round_answered: int
    """Pairs of that round answered so far, by any teacher."""
    round_size: int
    """Pairs the learner asked for in that round."""


class NextQuery(BaseModel):
    query: QueryOut | None
    run_id: int | None
    """The run this answer is about: the one asked for, else the pair's, else the caller's only
    open run (None: several runs and no pair)."""
    queue: QueueState
    progress: LabelProgress


class AnswerIn(Body):
    response: ResponseIn
    time_taken_ms: Annotated[int, Field(ge=0, le=86_400_000), JSON_INTEGER] | None = Field(
        None, description="Time from shown to answered"
    )


class LabelOut(BaseModel):
    id: int
    query_id: int
    run_id: int
    response: ResponseIn
    time_taken_ms: int | None
    created_at: datetime
    used: bool
    """The learner has taken it (it can no longer be undone)."""


class AnsweredNext(BaseModel):
    label: LabelOut
    next: NextQuery


class UndoIn(Body):
    run_id: Int | None = Field(None, description="Only this run's last answer")


class ReleaseIn(Body):
    """Pairs a teacher will not answer now (they left the label page): back to the queue."""

    run_id: Int | None = Field(None, description="Only this run's pairs")
    query_ids: list[Annotated[int, Field(ge=0, le=2**31 - 1), JSON_INTEGER]] | None = Field(
        None, max_length=100, description="Only these pairs (default: every pair the caller holds)"
    )


class ReleasedOut(BaseModel):
    released: int
    """Leases handed back."""


class DemonstrationOut(BaseModel):
    id: int
    run_id: int
    name: str
    length: int
    success: bool
    created_at: datetime
    used: bool
    """The learner has taken it."""
    rejected: bool
    """The learner could not use it (quarantined); the run went on without it."""
    rejected_reason: str | None
    """Why, for the admin and the uploader (null for other teachers)."""
    uploaded_by: int


class MetricPoint(BaseModel):
    step: int
    env_steps: int
    value: float


class EvaluationClip(BaseModel):
    trajectory_id: int
    url: str
    env_steps: int
    success: bool | None
    """Whether the rollout succeeded; null for a teacher of a run in study mode."""


class MetricsOut(BaseModel):
    run_id: int
    series: dict[str, list[MetricPoint]]


class InviteIn(Body):
    name: str = Field(min_length=1, max_length=120, pattern=PLAIN_TEXT)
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
    goal: str
    """What "better" means for the task, in one sentence (a run's instructions by default)."""


class SettingOut(BaseModel):
    key: str
    """Where RunCreate takes it: a top-level name (``alpha``), or a dotted path under ``config``."""
    top_level: bool
    path: str
    """Its RunConfig path (``ldre.alpha``)."""
    section: str | None
    json_schema: dict[str, Any]
    """JSON Schema of its value: type, enum, range, and its documentation as description."""
    default: Any


class MethodOut(BaseModel):
    name: Method
    label: str
    summary: str
    uses_demonstrations: bool
    uses_preferences: bool
    entropy_pretraining: bool
    sections: list[str]
    """The RunConfig sections it reads (its own settings, and which common ones apply)."""
    settings: list[SettingOut]
    """The method's own sections (``ldre``, ``pebble``, ...)."""


class MethodsOut(BaseModel):
    common: list[SettingOut]
    """RunCreate's top-level settings (every method)."""
    methods: list[MethodOut]


def setting_out(f: ConfigField) -> SettingOut:
    top = TOP_LEVEL_OF.get(f.path)
    default, schema = f.default, f.json_schema()
    if f.path in CHOSEN_BY_SERVER:
        default, schema = None, {**schema, "description": _chosen_help(f)}
    return SettingOut(key=top or f.path, top_level=top is not None, path=f.path, section=f.section,
                      json_schema=schema, default=default)  # fmt: skip


class TeleopOut(BaseModel):
    """A tele-operation session for one run."""

    url: str | None
    """The viewer the service started on this machine (open it in a browser); null where the
    service does not start viewers (then run ``command``)."""
    command: str
    """The ``ailp teleop`` command that opens the same viewer on the teacher's machine."""
    expires_at: datetime | None
    """When the session's token stops working (it works for this run only)."""
    idle_timeout_seconds: float | None
    """A started viewer stops after this long with no browser and no input (null: none started)."""


class TokenOut(BaseModel):
    id: int
    user_id: int
    user_name: str
    role: Role
    prefix: str
    """The token's first characters, to tell tokens apart (the token itself is never stored)."""
    created_at: datetime
    revoked_at: datetime | None
    expires_at: datetime | None
    """A session token's end (a tele-operation viewer's); null: valid until revoked."""
    run_ids: list[int]
    """Runs the token's user is invited to (empty for the admin, who sees all)."""
    run_scope: int | None
    """The one run a session token works for; null: the user's runs."""
    acts_as: Role
    """The rights the token carries: a session token acts as a teacher of its run, whatever
    its user's role."""
