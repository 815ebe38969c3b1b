"""Typed, frozen configuration of a learning run. Defaults are the paper's settings."""

from __future__ import annotations

import dataclasses
import enum
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints


@dataclass(frozen=True)
class Bounds:
    """The documented range of a numeric config field (of each element, for a tuple)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    max_len: int | None = None
    """Most elements of a tuple field."""

    def describe(self) -> str:
        def num(v: float) -> str:
            return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{v:g}"

        lo = f"[{num(self.ge)}" if self.ge is not None else f"({num(self.gt)}" if self.gt is not None else "(-inf"
        hi = f"{num(self.le)}]" if self.le is not None else f"{num(self.lt)})" if self.lt is not None else "inf)"
        return f"{lo}, {hi}"

    def contains(self, value: float) -> bool:
        try:
            v = float(value)
        except OverflowError:  # an int beyond any float
            return False
        return (
            math.isfinite(v)
            and (self.ge is None or v >= self.ge)
            and (self.gt is None or v > self.gt)
            and (self.le is None or v <= self.le)
            and (self.lt is None or v < self.lt)
        )


def bounded(default: Any, items: tuple[Bounds, ...] | None = None, **bounds: Any) -> Any:
    """A dataclass field with a documented range, checked by :func:`validate` (the one place);
    ``items`` gives a fixed-length tuple one range per position instead."""
    meta: dict[str, Any] = {"bounds": Bounds(**bounds)}
    if items is not None:
        meta["item_bounds"] = items
    return field(default=default, metadata=meta)


def pydantic_bounds(f: dataclasses.Field[Any]) -> dict[str, Any]:
    """The range of a ``bounded`` field as pydantic ``Field`` keywords (API schemas restate no bound)."""
    b = f.metadata.get("bounds")
    if not isinstance(b, Bounds):
        return {}
    return {k: getattr(b, k) for k in ("ge", "gt", "le", "lt") if getattr(b, k) is not None}


class PrefLoss(enum.StrEnum):
    HINGE = "hinge"
    """max(0, m - (R(xi1) - R(xi2))): active only when the preference is violated (eq. 9)."""
    SIGMOID = "sigmoid"
    """Bradley-Terry cross-entropy -log sigmoid(R(xi1) - R(xi2)) (the section-5 ablation)."""


class QuerySelection(enum.StrEnum):
    ENTROPY = "entropy"
    """The largest entropy of P(xi1 > xi2) under the current reward estimate (its ensemble mean)."""
    UNIFORM = "uniform"
    """Uniformly random pairs."""
    DISAGREEMENT = "disagreement"
    """The largest spread of P(xi1 > xi2) across a reward ensemble (PEBBLE's methods only)."""


class FeedbackKind(enum.StrEnum):
    """What a teacher answers about one query (``learner/feedback.py`` holds the responses)."""

    PREFERENCE = "preference"
    """The better of two clips, equal, or can't tell (the paper's protocol)."""
    RANKING = "ranking"
    """An order of the query's clips from best to worst, ties allowed, or can't tell."""
    RATING = "rating"
    """A score on a fixed 1-5 scale for each of the query's clips, or can't tell."""


class Method(enum.StrEnum):
    """The learning methods; each is a plug-in of ``backend/learner/algorithms`` (its registry
    says what each one uses)."""

    AILP = "ailp"
    AIRL = "airl"
    PEBBLE = "pebble"
    BC_PEBBLE = "bc-pebble"
    DREX_PEBBLE = "drex-pebble"
    SAC = "sac"


class Precision(enum.StrEnum):
    AUTO = "auto"
    """bfloat16 where the device multiplies bfloat16 natively (AVX512-BF16, AMX, recent GPUs),
    float32 elsewhere (``learner/precision.py``)."""
    FLOAT32 = "float32"
    """Every product in float32."""
    BFLOAT16 = "bfloat16"
    """Hidden-layer products in bfloat16 even where that is emulated (slow)."""


class DemoKind(enum.StrEnum):
    EXPERT = "expert"
    IMPERFECT = "imperfect"


@dataclass(frozen=True)
class SACConfig:
    lr: float = bounded(3e-4, gt=0, le=1)
    """Learning rate of actor, critics and temperature (paper Table 2)."""
    betas: tuple[float, float] = bounded((0.9, 0.999), ge=0, lt=1)
    """Adam betas (Table 2)."""
    batch_size: int = bounded(512, ge=1, le=65_536)
    """Replay minibatch size (Table 2)."""
    gamma: float = bounded(0.99, gt=0, lt=1)
    """Discount factor (Table 2)."""
    init_temperature: float = bounded(0.1, gt=0, le=100)
    """Initial entropy temperature of SAC (Table 2; logged as ``train/sac_temperature``, not to be
    confused with AILP's preference weight ``ldre.alpha``)."""
    tau: float = bounded(0.005, gt=0, le=1)
    """Critic target EMA rate (Table 2)."""
    target_update_interval: int = bounded(2, ge=1, le=1_000_000)
    """Critic target update every this many updates (Table 2)."""
    actor_update_interval: int = bounded(1, ge=1, le=1_000_000)
    """Actor and temperature update every this many critic updates (PEBBLE's default)."""
    hidden_sizes: tuple[int, ...] = bounded((256, 256, 256), ge=1, le=4096, max_len=8)
    """Hidden layers of the actor and of each critic (Table 2)."""
    log_std_bounds: tuple[float, float] = bounded((-5.0, 2.0), items=(Bounds(ge=-20, le=0), Bounds(gt=0, le=20)))
    """Clamp of the actor's log standard deviation (PEBBLE's default)."""
    fused_adam: bool = True
    """Adam as one fused kernel per step (same maths, fewer Python round trips)."""
    precision: Precision = Precision.AUTO
    """Float type of the products between hidden layers (accumulation is float32). Input and
    output layers, losses, weights and Adam stay float32 in every mode. bfloat16 trains ~1.75x
    faster on a CPU with AVX512-BF16; its learning curves beside float32's and SB3's are in
    ``bench/results/learning_comparison_summary.json``."""
    buffer_capacity: int = bounded(1_000_000, ge=1, le=10_000_000)
    """Replay buffer size in transitions."""


@dataclass(frozen=True)
class LDREConfig:
    hidden_sizes: tuple[int, ...] = bounded((64, 64), ge=1, le=4096, max_len=8)
    """Hidden layers of phi(s, a) (paper section 5: 2x64)."""
    lr: float = bounded(3e-4, gt=0, le=1)
    """Adam learning rate of phi."""
    update_interval: int = bounded(20, ge=1, le=1_000_000)
    """One LDRE gradient step every this many environment steps (section 5)."""
    batch_size: int = bounded(256, ge=1, le=65_536)
    """Demonstration and replay (s, a) pairs per demonstration-loss update, each; replay pairs
    are drawn uniformly from the whole buffer (the policy samples M of eq. 8)."""
    pref_batch_size: int = bounded(16, ge=1, le=4096)
    """Preference pairs per preference-loss update (a minibatch of the preference window)."""
    alpha: float = bounded(1.0, ge=0, le=1e6)
    """Weight of the preference loss (section 4.3, appendix D.3)."""
    pref_loss: PrefLoss = PrefLoss.HINGE
    """Hinge (AILP) or sigmoid/Bradley-Terry (ablation)."""
    use_log_pi: bool = True
    """R(xi) includes log pi_k(a|s); False is the 'without log pi' ablation."""
    margin: float = bounded(0.1, ge=0, le=1000)
    """Hinge margin m, on the per-step mean scale of R (see ``preferences.py``)."""
    max_preferences: int = bounded(300, ge=1, le=1_000_000)
    """Only the most recent this many (non-skipped) answers are used (section 5), each with all
    the comparisons it expanded to (a pair's answer is one; a ranking of k, k(k-1)/2)."""
    action_clip: float = bounded(1.0 - 1e-4, gt=0, lt=1)
    """Stored actions are clipped to +-this before atanh in log pi (experts act at exactly +-1)."""
    updates_per_interval: int = bounded(1, ge=1, le=1000)
    """LDRE gradient steps at each update (the LEOPARD preprint found AILP sensitive to it)."""
    gradient_penalty: float = bounded(0.0, ge=0, le=1e4)
    """Weight of a gradient penalty on phi, (|grad phi| - 1)^2 at points drawn uniformly between
    a replay and a demonstration (s, a) pair of each demonstration-loss batch (Gulrajani et al.
    2017; the choice that mattered most in Orsini et al. 2021's study of adversarial imitation).
    0: off, as in the paper. A stabiliser to try: it keeps the reward -phi from sharpening
    without bound between the policy's and the expert's samples."""


@dataclass(frozen=True)
class PebbleConfig:
    ensemble_size: int = bounded(3, ge=1, le=32)
    """Reward networks in the ensemble (Lee et al. 2021; B-Pref)."""
    hidden_sizes: tuple[int, ...] = bounded((256, 256, 256), ge=1, le=4096, max_len=8)
    """Hidden layers of each reward network (LeakyReLU, tanh output; B-Pref)."""
    lr: float = bounded(3e-4, gt=0, le=1)
    """Adam learning rate of the reward networks (B-Pref)."""
    batch_size: int = bounded(128, ge=1, le=4096)
    """Preference pairs per reward gradient step (B-Pref)."""
    max_epochs: int = bounded(50, ge=1, le=10_000)
    """Epochs over all labels at most, per reward update (B-Pref's reward_update)."""
    accuracy_stop: float = bounded(0.97, gt=0, le=1)
    """A reward update stops once its training accuracy exceeds this (B-Pref)."""
    poll_interval: int = bounded(20, ge=1, le=1_000_000)
    """Look for new labels every this many environment steps; the reward is trained only when
    some arrived (the paper's schedule), and the replay is relabelled by it."""
    max_preferences: int = bounded(10_000, ge=1, le=1_000_000)
    """The most recent this many (non-skipped) answers, with all their comparisons, train the
    reward (B-Pref keeps them all)."""
    precision: Precision = Precision.FLOAT32
    """Float type of the products between the reward members' hidden layers, as
    ``sac.precision``; input and output layers, the loss and the weights stay float32. A reward
    update late in a run (50 epochs over every labelled step) is most of the PEBBLE family's wall
    time, and bfloat16 ran its epochs about 3x faster on AVX512-BF16 (``bench/reward_update.py``).
    float32 by default: the grids' PEBBLE cells ran in float32, and the learning check of
    bfloat16 rewards (docs/results/speed-check-rewards, 3 seeds on button-press) could not tell
    the two apart: PEBBLE barely learns there in 20k steps in either precision, so the check
    has no power to clear bfloat16 (issue 24)."""


@dataclass(frozen=True)
class BCConfig:
    steps: int = bounded(1000, ge=0, le=1_000_000)
    """Gradient steps of behaviour cloning on the demonstrations, before any environment step."""
    lr: float = bounded(1e-3, gt=0, le=1)
    """Adam learning rate of behaviour cloning."""
    batch_size: int = bounded(256, ge=1, le=65_536)
    """Demonstration (s, a) pairs per behaviour-cloning step."""


@dataclass(frozen=True)
class DrexConfig:
    noise_levels: tuple[float, ...] = bounded((0.0, 0.25, 0.5, 0.75, 1.0), ge=0, le=1, max_len=20)
    """Epsilon of the epsilon-greedy noise injected into the BC policy, one set of rollouts per
    level (Brown et al. 2019); lower noise is preferred."""
    rollouts_per_level: int = bounded(2, ge=1, le=100)
    """Rollouts of the noisy BC policy at each noise level."""


@dataclass(frozen=True)
class FeedbackConfig:
    prefs_per_round: int = bounded(20, ge=0, le=1000)
    """Queries asked per round (section 5): each is one teacher answer, whatever its kind."""
    kind: FeedbackKind = FeedbackKind.PREFERENCE
    """What the teacher answers: a preference between two clips (the paper's), a ranking or a
    rating of ``clips_per_query`` clips; every answer is expanded into pairwise comparisons."""
    clips_per_query: int = bounded(2, ge=2, le=6)
    """Clips shown in one query; 2 for a preference."""
    query_interval: int = bounded(5000, ge=1, le=1_000_000_000)
    """Environment steps between query rounds (section 5); the first round follows pre-training."""
    selection: QuerySelection = QuerySelection.ENTROPY
    """Entropy-based (largest entropy of P(xi1 > xi2)) or uniform query selection."""
    pool_size: int = bounded(40, ge=2, le=10_000)
    """Queries are pairs among the most recent this many trajectories."""
    gold_rate: float = bounded(0.0, ge=0.0, le=0.5)
    """Share of each round's queries that are gold: clips whose true returns are far apart, so
    the oracle knows the answer (``learner/gold.py``). They are shown like any other; each
    teacher's answers to them are scored and, unless gold_trains, not trained on. 0: none."""
    gold_trains: bool = False
    """Train on the answers to gold queries as well (by default they only measure the teacher)."""
    gold_gate_after: int = bounded(0, ge=0, le=100_000)
    """Gold answers after which each teacher of a service run is checked (0: no gate): one whose
    gold accuracy is below gold_gate_accuracy has their further labels held back from the
    learner, until the admin releases or drops them on the Teachers card."""
    gold_gate_accuracy: float = bounded(0.7, ge=0.0, le=1.0)
    """The gold accuracy a teacher must keep once checked (share of clip pairs ordered right)."""
    show_prediction: bool = False
    """Show teachers, under each clip, the learner's reward per frame, its predicted answer and
    why it asked (admins always see it). Off by default: the learner's guess can bias a teacher."""
    study_mode: bool = False
    """A study of people teaching: its teachers see no true return, reward or success (not in
    metrics, events, the run's settings or evaluation clips); admins see everything."""


@dataclass(frozen=True)
class PretrainConfig:
    random_steps: int = bounded(1000, ge=0, le=10_000_000)
    """Uniform random actions, and no updates, at the start of every run (PEBBLE: 1000)."""
    entropy_steps: int = bounded(9000, ge=0, le=10_000_000)
    """SAC steps on the state-entropy intrinsic reward after the random ones (PEBBLE: 9000);
    pre-training ends at the first episode end after random_steps + entropy_steps."""
    knn_k: int = bounded(5, ge=1, le=100)
    """k of the k-nearest-neighbour state-entropy estimate."""
    cache: bool = True
    """Reuse one pre-training per (task, seed, settings) across runs (paper section 5)."""


@dataclass(frozen=True)
class EvalConfig:
    interval: int = bounded(10_000, ge=1, le=1_000_000_000)
    """Evaluate every this many learning steps (pre-training excluded)."""
    episodes: int = bounded(10, ge=0, le=1000)
    """Evaluation rollouts, deterministic (mean) actions."""


@dataclass(frozen=True)
class RunConfig:
    task: str = "button-press"
    """A Meta-World v3 task, point-reach, or any Gymnasium id."""
    method: Method = Method.AILP
    """The learning method."""
    seed: int = bounded(0, ge=0, le=2**32 - 1)
    """Seeds every generator of the run."""
    steps: int = bounded(300_000, ge=1, le=100_000_000)
    """Learning steps after pre-training (the paper does not count pre-training)."""
    demos: int = bounded(1, ge=0, le=100)
    """Demonstrations given at the start."""
    demo_kind: DemoKind = DemoKind.EXPERT
    """Scripted expert or degraded (imperfect) expert."""
    demo_file: str | None = None
    """Load demonstrations from this .npz instead of generating them."""
    init_from: str | None = None
    """Start from an exported teaching dataset: its demonstrations and answered queries are the
    run's at step 0. An hf export folder (``ailp export --format hf``), or in the service
    ``run:ID``, a run of the same service. Its task must be this run's."""
    teacher: str = "oracle"
    """Simulated teacher: oracle, stochastic, myopic, mistake, skip, equal."""
    checkpoint_interval: int = bounded(10_000, ge=1, le=1_000_000_000)
    """Save a resumable checkpoint every this many environment steps (at an episode end)."""
    device: str = "cpu"
    """Torch device."""
    threads: int = bounded(2, ge=1, le=256)
    """Torch intra-op threads."""
    data_dir: str = "data"
    """Cache folder for generated demonstrations and shared pre-trainings."""
    sac: SACConfig = field(default_factory=SACConfig)
    """Soft Actor-Critic (every method)."""
    ldre: LDREConfig = field(default_factory=LDREConfig)
    """The log-density-ratio estimator (AILP, AIRL)."""
    pebble: PebbleConfig = field(default_factory=PebbleConfig)
    """The reward ensemble of PEBBLE and its BC/D-REX-initialised variants."""
    bc: BCConfig = field(default_factory=BCConfig)
    """Behaviour cloning (BC+PEBBLE, D-REX+PEBBLE)."""
    drex: DrexConfig = field(default_factory=DrexConfig)
    """Automatic preferences from noise injection (D-REX+PEBBLE)."""
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
    """The preference schedule and query selection (every method that asks)."""
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    """Random steps and state-entropy pre-training."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Evaluation rollouts (every method)."""


COMMON_FIELDS: dict[str, str] = {
    "task": "task",
    "method": "method",
    "demos": "demos",
    "demo_kind": "demo_kind",
    "demo_file": "demo_file",
    "init_from": "init_from",
    "steps": "steps",
    "seed": "seed",
    "teacher": "teacher",
    "device": "device",
    "threads": "threads",
    "feedback.prefs_per_round": "prefs_per_round",
    "feedback.query_interval": "query_interval",
    "feedback.selection": "query_selection",
    "feedback.kind": "feedback_kind",
    "feedback.clips_per_query": "clips_per_query",
    "ldre.alpha": "alpha",
    "ldre.pref_loss": "pref_loss",
    "ldre.use_log_pi": "log_pi",
    "sac.precision": "precision",
}
"""RunConfig fields set by a short name, by dotted path: the CLI's ``--alpha`` and the API's
top-level ``alpha`` (what most runs change). Every other field is set by its path: the CLI's
``--ldre.margin``, the API's ``config.ldre.margin``."""

_T = TypeVar("_T")


class ConfigError(ValueError):
    """A config value is wrong; the message names the field."""


def short_repr(value: Any, limit: int = 40) -> str:
    """``repr`` cut to ``limit`` characters: error messages never echo a megabyte back."""
    r = repr(value)
    return r if len(r) <= limit else r[: limit - 3] + "..."


def _coerce(name: str, tp: Any, value: Any) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(f"{name}: expected a table, got {short_repr(value)}")
        return from_dict(tp, value, prefix=f"{name}.")
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(str(m.value) for m in tp)
            raise ConfigError(f"{name}: {short_repr(value)} is not one of {allowed}") from None
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name}: expected a list, got {short_repr(value)}")
        args = get_args(tp)
        inner = args[0]
        return tuple(_coerce(name, inner, v) for v in value)
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{name}: {short_repr(value)} is not one of {get_args(tp)}")
        return value
    args = get_args(tp)
    if args and type(None) in args:  # Optional
        if value is None:
            return None
        tp = next(a for a in args if a is not type(None))
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp is int and isinstance(value, float) and value.is_integer():
        return int(value)  # JSON has one number type: 512.0 is the integer 512
    if tp is bool and isinstance(value, bool):
        return value
    if tp is str and isinstance(value, str):
        return value
    raise ConfigError(f"{name}: expected {getattr(tp, '__name__', tp)}, got {short_repr(value)}")


def from_dict(cls: type[_T], data: dict[str, Any], prefix: str = "") -> _T:
    """Build a config dataclass from a (TOML/JSON) dict, naming any bad or unknown field."""
    hints = get_type_hints(cls)
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{prefix}{short_repr(unknown[0])[1:-1]}: not a config field")
    kwargs = {k: _coerce(prefix + k, hints[k], v) for k, v in data.items()}
    return cls(**kwargs)


def to_dict(cfg: Any) -> dict[str, Any]:
    """JSON-safe dict of a config dataclass (enums as values, tuples as lists)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in fields(v)}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    return dict(conv(cfg))


def load_config_file(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"--config: no such file {path}")
    try:
        if path.suffix == ".json":
            import json

            return dict(json.loads(path.read_text()))
        return tomllib.loads(path.read_text())
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"--config: cannot parse {path}: {exc}") from None


def merge_config(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` layered on ``base``, section by section (defaults < config file < flags)."""
    merged = dict(base)
    for k, v in over.items():
        merged[k] = merge_config(merged[k], v) if isinstance(v, dict) and isinstance(merged.get(k), dict) else v
    return merged


def _check_bounds(cfg: Any, prefix: str = "") -> None:
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        name = prefix + f.name
        if dataclasses.is_dataclass(value):
            _check_bounds(value, name + ".")
            continue
        b = f.metadata.get("bounds")
        if not isinstance(b, Bounds):
            continue
        per_item = f.metadata.get("item_bounds")
        if per_item is not None:
            if len(value) != len(per_item):
                raise ConfigError(f"{name}: must have {len(per_item)} elements, got {len(value)}")
            for i, (v, ib) in enumerate(zip(value, per_item, strict=True)):
                if not ib.contains(v):
                    raise ConfigError(f"{name}: element {i} must be in {ib.describe()}, got {short_repr(v)}")
            continue
        values = value if isinstance(value, tuple) else (value,)
        if isinstance(value, tuple):
            if not 1 <= len(value) <= (b.max_len or len(value)):
                raise ConfigError(f"{name}: must have 1 to {b.max_len} elements, got {len(value)}")
            what = "every element must be"
        else:
            what = "must be"
        for v in values:
            if not b.contains(v):
                raise ConfigError(f"{name}: {what} in {b.describe()}, got {short_repr(v)}")


def validate(cfg: RunConfig) -> None:
    """Every field's documented range (``bounded``), and what one field alone cannot say."""
    _check_bounds(cfg)
    checks: list[tuple[bool, str]] = [
        (len(cfg.sac.betas) == 2, "sac.betas: must have 2 elements"),
        (
            cfg.feedback.kind is not FeedbackKind.PREFERENCE or cfg.feedback.clips_per_query == 2,
            "feedback.clips_per_query: a preference compares 2 clips; "
            f"set feedback.kind to ranking or rating to show {cfg.feedback.clips_per_query}",
        ),
        (
            cfg.feedback.clips_per_query <= cfg.feedback.pool_size,
            f"feedback.clips_per_query: at most feedback.pool_size ({cfg.feedback.pool_size})",
        ),
    ]
    for ok, msg in checks:
        if not ok:
            raise ConfigError(msg)
