"""Typed, frozen configuration of a learning run. Defaults are the paper's settings."""

from __future__ import annotations

import dataclasses
import enum
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints


class PrefLoss(enum.StrEnum):
    HINGE = "hinge"
    """max(0, m - (R(xi1) - R(xi2))): active only when the preference is violated (eq. 9)."""
    SIGMOID = "sigmoid"
    """Bradley-Terry cross-entropy -log sigmoid(R(xi1) - R(xi2)) (the section-5 ablation)."""


class QuerySelection(enum.StrEnum):
    ENTROPY = "entropy"
    UNIFORM = "uniform"


class Method(enum.StrEnum):
    AILP = "ailp"
    SAC = "sac"
    """Reference only: SAC on the true environment reward (never a teaching method)."""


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
    lr: float = 3e-4
    """Learning rate of actor, critics and temperature (paper Table 2)."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam betas (Table 2)."""
    batch_size: int = 512
    """Replay minibatch size (Table 2)."""
    gamma: float = 0.99
    """Discount factor (Table 2)."""
    init_temperature: float = 0.1
    """Initial entropy temperature alpha_SAC (Table 2)."""
    tau: float = 0.005
    """Critic target EMA rate (Table 2)."""
    target_update_interval: int = 2
    """Critic target update every this many updates (Table 2)."""
    actor_update_interval: int = 1
    """Actor and temperature update every this many critic updates (PEBBLE's default)."""
    hidden_sizes: tuple[int, ...] = (256, 256, 256)
    """Hidden layers of the actor and of each critic (Table 2)."""
    log_std_bounds: tuple[float, float] = (-5.0, 2.0)
    """Clamp of the actor's log standard deviation (PEBBLE's default)."""
    fused_adam: bool = True
    """Adam as one fused kernel per step (same maths, fewer Python round trips)."""
    precision: Precision = Precision.AUTO
    """Float type of the products between hidden layers (accumulation is float32). Input and
    output layers, losses, weights and Adam stay float32 in every mode. bfloat16 trains ~1.75x
    faster on a CPU with AVX512-BF16; its learning curves beside float32's and SB3's are in
    ``bench/results/learning_comparison_summary.json``."""
    buffer_capacity: int = 1_000_000
    """Replay buffer size in transitions."""


@dataclass(frozen=True)
class LDREConfig:
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layers of phi(s, a) (paper section 5: 2x64)."""
    lr: float = 3e-4
    """Adam learning rate of phi."""
    update_interval: int = 20
    """One LDRE gradient step every this many environment steps (section 5)."""
    batch_size: int = 256
    """Demonstration and replay (s, a) pairs per demonstration-loss update, each; replay pairs
    are drawn uniformly from the whole buffer (the policy samples M of eq. 8)."""
    pref_batch_size: int = 16
    """Preference pairs per preference-loss update (a minibatch of the preference window)."""
    alpha: float = 1.0
    """Weight of the preference loss (section 4.3, appendix D.3)."""
    pref_loss: PrefLoss = PrefLoss.HINGE
    """Hinge (AILP) or sigmoid/Bradley-Terry (ablation)."""
    use_log_pi: bool = True
    """R(xi) includes log pi_k(a|s); False is the 'without log pi' ablation."""
    margin: float = 0.1
    """Hinge margin m, on the per-step mean scale of R (see ``preferences.py``)."""
    max_preferences: int = 300
    """Only the most recent this many (non-skipped) preferences are used (section 5)."""
    action_clip: float = 1.0 - 1e-4
    """Stored actions are clipped to +-this before atanh in log pi (experts act at exactly +-1)."""


@dataclass(frozen=True)
class FeedbackConfig:
    prefs_per_round: int = 20
    """Preference queries asked per round (section 5)."""
    query_interval: int = 5000
    """Environment steps between query rounds (section 5); the first round follows pre-training."""
    selection: QuerySelection = QuerySelection.ENTROPY
    """Entropy-based (largest entropy of P(xi1 > xi2)) or uniform query selection."""
    pool_size: int = 40
    """Queries are pairs among the most recent this many trajectories."""


@dataclass(frozen=True)
class PretrainConfig:
    random_steps: int = 1000
    """Uniform random actions, and no updates, at the start of every run (PEBBLE: 1000)."""
    entropy_steps: int = 9000
    """SAC steps on the state-entropy intrinsic reward after the random ones (PEBBLE: 9000);
    pre-training ends at the first episode end after random_steps + entropy_steps."""
    knn_k: int = 5
    """k of the k-nearest-neighbour state-entropy estimate."""
    cache: bool = True
    """Reuse one pre-training per (task, seed, settings) across runs (paper section 5)."""


@dataclass(frozen=True)
class EvalConfig:
    interval: int = 10_000
    """Evaluate every this many learning steps (pre-training excluded)."""
    episodes: int = 10
    """Evaluation rollouts, deterministic (mean) actions."""


@dataclass(frozen=True)
class RunConfig:
    task: str = "button-press"
    """A Meta-World v3 task, point-reach, or any Gymnasium id."""
    method: Method = Method.AILP
    """The learning method."""
    seed: int = 0
    """Seeds every generator of the run."""
    steps: int = 300_000
    """Learning steps after pre-training (the paper does not count pre-training)."""
    demos: int = 1
    """Demonstrations given at the start."""
    demo_kind: DemoKind = DemoKind.EXPERT
    """Scripted expert or degraded (imperfect) expert."""
    demo_file: str | None = None
    """Load demonstrations from this .npz instead of generating them."""
    teacher: str = "oracle"
    """Simulated teacher: oracle, stochastic, myopic, mistake, skip, equal."""
    checkpoint_interval: int = 10_000
    """Save a resumable checkpoint every this many environment steps (at an episode end)."""
    device: str = "cpu"
    """Torch device."""
    threads: int = 2
    """Torch intra-op threads."""
    data_dir: str = "data"
    """Cache folder for generated demonstrations and shared pre-trainings."""
    sac: SACConfig = field(default_factory=SACConfig)
    ldre: LDREConfig = field(default_factory=LDREConfig)
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)


_T = TypeVar("_T")


class ConfigError(ValueError):
    """A config value is wrong; the message names the field."""


def _coerce(name: str, tp: Any, value: Any) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(f"{name}: expected a table, got {value!r}")
        return from_dict(tp, value, prefix=f"{name}.")
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(str(m.value) for m in tp)
            raise ConfigError(f"{name}: {value!r} is not one of {allowed}") from None
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name}: expected a list, got {value!r}")
        args = get_args(tp)
        inner = args[0]
        return tuple(_coerce(name, inner, v) for v in value)
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{name}: {value!r} is not one of {get_args(tp)}")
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
    if tp is bool and isinstance(value, bool):
        return value
    if tp is str and isinstance(value, str):
        return value
    raise ConfigError(f"{name}: expected {getattr(tp, '__name__', tp)}, got {value!r}")


def from_dict(cls: type[_T], data: dict[str, Any], prefix: str = "") -> _T:
    """Build a config dataclass from a (TOML/JSON) dict, naming any bad or unknown field."""
    hints = get_type_hints(cls)
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"unknown config field {prefix}{unknown[0]}")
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


def validate(cfg: RunConfig) -> None:
    """Range checks that types alone cannot express."""
    checks: list[tuple[bool, str]] = [
        (cfg.steps > 0, "steps: must be > 0"),
        (cfg.demos >= 0, "demos: must be >= 0"),
        (cfg.sac.batch_size > 0, "sac.batch_size: must be > 0"),
        (0 < cfg.sac.gamma < 1, "sac.gamma: must be in (0, 1)"),
        (0 < cfg.sac.tau <= 1, "sac.tau: must be in (0, 1]"),
        (cfg.sac.lr > 0, "sac.lr: must be > 0"),
        (cfg.sac.init_temperature > 0, "sac.init_temperature: must be > 0"),
        (cfg.sac.buffer_capacity > 0, "sac.buffer_capacity: must be > 0"),
        (
            len(cfg.sac.hidden_sizes) >= 1 and min(cfg.sac.hidden_sizes) >= 1,
            "sac.hidden_sizes: must be one or more positive layer widths",
        ),
        (cfg.ldre.alpha >= 0, "ldre.alpha: must be >= 0"),
        (cfg.ldre.margin >= 0, "ldre.margin: must be >= 0"),
        (cfg.ldre.update_interval > 0, "ldre.update_interval: must be > 0"),
        (cfg.ldre.max_preferences > 0, "ldre.max_preferences: must be > 0"),
        (0 < cfg.ldre.action_clip < 1, "ldre.action_clip: must be in (0, 1)"),
        (cfg.feedback.prefs_per_round >= 0, "feedback.prefs_per_round: must be >= 0"),
        (cfg.feedback.query_interval > 0, "feedback.query_interval: must be > 0"),
        (cfg.feedback.pool_size >= 2, "feedback.pool_size: must be >= 2"),
        (cfg.pretrain.random_steps >= 0, "pretrain.random_steps: must be >= 0"),
        (cfg.pretrain.entropy_steps >= 0, "pretrain.entropy_steps: must be >= 0"),
        (cfg.pretrain.knn_k >= 1, "pretrain.knn_k: must be >= 1"),
        (cfg.eval.interval > 0, "eval.interval: must be > 0"),
        (cfg.eval.episodes >= 0, "eval.episodes: must be >= 0"),
        (cfg.checkpoint_interval > 0, "checkpoint_interval: must be > 0"),
        (cfg.threads >= 1, "threads: must be >= 1"),
    ]
    for ok, msg in checks:
        if not ok:
            raise ConfigError(msg)
