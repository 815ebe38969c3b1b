"""How noisy is a teacher? A maximum-likelihood fit of B-Pref's teacher model to their answers.

On a simulated task every clip's true return is known, so each answered pair is a margin
``d = R(first) - R(second)`` and a choice. For the strict answers (first or second) the model is
B-Pref's stochastic teacher with a mistake rate and a position bias::

    P(first) = eps + (1 - 2 eps) * sigmoid(beta * d + bias)

- ``beta``: rationality (Bradley-Terry on the return difference); large is "goes by return",
- ``eps``: the share of answers that are flipped whatever the margin,
- ``bias``: log-odds in favour of the first (left) clip, at equal returns.

so a fit reads "like a B-Pref teacher with beta = ..., eps = ..." (``TeacherParams`` of
``simulated.py`` has the same three fields). Intervals are profile-likelihood intervals: the
values whose profile log-likelihood is within chi2_1(level) / 2 of the maximum. They are honest
at the edges where Wald intervals are not: an oracle's beta has no upper end (``inf``), a careful
teacher's eps starts at 0, and a bias that the answers cannot show (a teacher who never meets a
close pair) spans the whole range.

Equal and can't-tell are not part of the choice model; their rates are given overall and per
band of |margin| (terciles), since a person says "equal" mostly when the clips are close.
Rankings are fitted with the same three parameters in ``ranking_fit.py``; ratings are not.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from threading import Lock
from typing import ClassVar, Literal

import numpy as np
from scipy import optimize, stats

from backend.learner.feedback import Choice
from backend.teachers.simulated import TEACHER_PRESETS, TeacherParams

MIN_STRICT = 10
"""Strict answers (first or second) below which no model is fitted; rates are still given."""
BETA_RANGE = (1e-3, 1e3)
"""beta times the median |margin| is searched in this range; its upper end reads as inf."""
BIAS_LIMIT = 6.0
"""|bias| is searched up to this (log-odds; sigmoid(6) = 0.998); the limit reads as inf."""
_GRID = 21


@dataclass(frozen=True)
class Judged:
    """One answered pair whose clips' true returns are known."""

    margin: float
    """True return of the first (left) clip minus the second's."""
    choice: Choice | None
    """The answer; None is can't tell."""


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float
    high: float
    """May be ``inf`` (beta of a teacher who never goes against the return; |bias| unbounded)."""


@dataclass(frozen=True)
class MarginBand:
    """The equal and can't-tell rates among answers whose |margin| lies in [low, high]."""

    low: float
    high: float
    answers: int
    equal: Estimate
    cant_tell: Estimate


@dataclass(frozen=True)
class TeacherFit:
    answers: int
    """Answered pairs with known returns (can't tell included)."""
    strict: int
    """Of them, first or second: what the choice model is fitted to."""
    agreement: Estimate | None
    """Share of strict answers on pairs of unequal return that match the oracle (Wilson)."""
    beta: Estimate | None
    epsilon: Estimate | None
    position_bias: Estimate | None
    """None when there are fewer than ``MIN_STRICT`` strict answers."""
    equal_rate: Estimate
    cant_tell_rate: Estimate
    by_margin: tuple[MarginBand, ...]
    level: float
    closest: str | None = None
    """The simulated teacher preset under which these answers are most likely (B-Pref's
    profiles; the myopic one is left out, as it needs each clip's per-step rewards)."""
    kind: Literal["preference", "ranking"] = "preference"
    """Pairs (this module) or rankings (``ranking_fit.py``)."""


def simulated_pairs(params: TeacherParams, n: int, seed: int, spread: float = 200.0) -> list[Judged]:
    """n pairs of true returns drawn uniformly from [0, spread], answered by a simulated teacher
    with these parameters: answers whose truth is known, for checking the fit
    (``bench/teacher_fit.py``, the tests). Returns and the teacher draw from separate streams."""
    from backend.learner.config import FeedbackKind
    from backend.learner.feedback import CantTell, PreferenceResponse
    from backend.teachers.simulated import SimulatedTeacher

    returns_seed, teacher_seed = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(returns_seed)
    teacher = SimulatedTeacher(params, seed=int(teacher_seed.generate_state(1)[0]))
    out = []
    for _ in range(n):
        r = rng.uniform(0.0, spread, size=2)
        response = teacher.respond(FeedbackKind.PREFERENCE, [float(r[0]), float(r[1])])
        assert isinstance(response, PreferenceResponse | CantTell)
        out.append(Judged(float(r[0] - r[1]), None if isinstance(response, CantTell) else response.choice))
    return out


def wilson(k: int, n: int, level: float = 0.95) -> Estimate:
    """The Wilson score interval of a rate k / n (n > 0)."""
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return Estimate(p, max(0.0, centre - half), min(1.0, centre + half))


class ChoiceModel:
    """A negative log-likelihood in theta = (log beta~, eps, bias), where beta~ = beta * scale is
    beta in units of the median |margin|; ``__call__`` gives it with its gradient. Pairs and
    rankings (``ranking_fit.py``) are two of them, minimised and profiled alike."""

    scale: float
    grid: ClassVar[int] = _GRID
    """Points per parameter on which the profile is first evaluated."""
    bounds: ClassVar[list[tuple[float, float]]] = [
        (math.log(BETA_RANGE[0]), math.log(BETA_RANGE[1])),
        (0.0, 0.5),
        (-BIAS_LIMIT, BIAS_LIMIT),
    ]

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        raise NotImplementedError

    def minimise(
        self, starts: Sequence[Sequence[float]], fixed: int | None = None, value: float = 0.0
    ) -> tuple[float, np.ndarray]:
        """The lowest NLL from these starts, with coordinate ``fixed`` held at ``value``."""
        free = [i for i in range(3) if i != fixed]
        best: tuple[float, np.ndarray] | None = None
        for start in starts:
            full = np.asarray(start, dtype=np.float64).copy()

            def f(x: np.ndarray, full: np.ndarray = full) -> tuple[float, np.ndarray]:
                full[free] = x
                if fixed is not None:
                    full[fixed] = value
                nll, grad = self(full)
                return nll, grad[free]

            res = optimize.minimize(f, full[free], jac=True, method="L-BFGS-B", bounds=[self.bounds[i] for i in free])
            theta = full.copy()
            theta[free] = res.x
            if fixed is not None:
                theta[fixed] = value
            if best is None or res.fun < best[0]:
                best = (float(res.fun), theta)
        assert best is not None
        return best


def median_margin(margins: np.ndarray) -> float:
    """The median |margin| of the nonzero ones (1 if none): the unit beta is searched in."""
    nonzero = np.abs(margins[margins != 0])
    return float(np.median(nonzero)) if len(nonzero) else 1.0


class _Likelihood(ChoiceModel):
    """The strict answers to pairs: B-Pref's teacher with a mistake rate and a position bias."""

    def __init__(self, margins: np.ndarray, first: np.ndarray) -> None:
        self.scale = median_margin(margins)
        self.d = margins / self.scale
        self.y = first.astype(np.float64)

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        u, eps, bias = theta
        beta = math.exp(u)
        z = beta * self.d + bias
        s = 0.5 * (1.0 + np.tanh(0.5 * z))  # sigmoid without overflow
        p = np.clip(eps + (1.0 - 2.0 * eps) * s, 1e-12, 1.0 - 1e-12)
        y = self.y
        nll = -float(np.sum(y * np.log(p) + (1.0 - y) * np.log1p(-p)))
        dp = -(y / p - (1.0 - y) / (1.0 - p))  # dNLL/dp
        ds = dp * (1.0 - 2.0 * eps) * s * (1.0 - s)  # dNLL/dz
        grad = np.array([float(np.sum(ds * beta * self.d)), float(np.sum(dp * (1.0 - 2.0 * s))), float(np.sum(ds))])
        return nll, grad


def _profile_interval(lik: ChoiceModel, i: int, theta: np.ndarray, nll: float, level: float) -> tuple[float, float]:
    """The ends of {x : 2 (profile NLL(x) - NLL(theta)) <= chi2_1(level)} for coordinate i: the
    grid brackets each end, and brentq finds it."""
    lo, hi = lik.bounds[i]
    grid = np.union1d(np.linspace(lo, hi, lik.grid), [theta[i]])
    cut = float(stats.chi2.ppf(level, 1)) / 2.0
    prof = np.empty(len(grid))
    for j, x in enumerate(grid):
        prof[j] = lik.minimise([list(theta)], fixed=i, value=float(x))[0] - nll
    prof = np.maximum(prof, 0.0)  # a start that beat the global search is within its own cut
    inside = prof <= cut
    k = int(np.searchsorted(grid, theta[i]))
    a = k
    while a > 0 and inside[a - 1]:
        a -= 1
    b = k
    while b < len(grid) - 1 and inside[b + 1]:
        b += 1

    def profile(x: float) -> float:
        return lik.minimise([list(theta)], fixed=i, value=x)[0] - nll - cut

    def cross(j_in: int, j_out: int) -> float:  # where the profile meets the cut, between two grid points
        try:
            return float(optimize.brentq(profile, float(grid[j_in]), float(grid[j_out]), xtol=1e-6))
        except ValueError:  # no sign change after re-minimising: the grid's own crossing
            return float(grid[j_in])

    low = float(grid[0]) if a == 0 else cross(a, a - 1)
    high = float(grid[-1]) if b == len(grid) - 1 else cross(b, b + 1)
    return low, high


def choice_estimates(lik: ChoiceModel, level: float) -> tuple[Estimate, Estimate, Estimate]:
    """beta, eps and the bias at the likelihood's maximum, each with its profile interval."""
    starts = [(u, eps, 0.0) for u in (-2.0, 0.0, 2.0, 5.0) for eps in (0.02, 0.2)]
    nll, theta = lik.minimise(starts)
    (u_lo, u_hi), (e_lo, e_hi), (b_lo, b_hi) = (_profile_interval(lik, i, theta, nll, level) for i in range(3))
    u_top, b_top = lik.bounds[0][1], BIAS_LIMIT

    def beta_of(u: float) -> float:
        return math.inf if u >= u_top - 1e-9 else math.exp(u) / lik.scale

    def bias_of(b: float) -> float:
        return math.copysign(math.inf, b) if abs(b) >= b_top - 1e-9 else b

    beta = Estimate(beta_of(float(theta[0])), math.exp(u_lo) / lik.scale, beta_of(u_hi))
    eps = Estimate(float(theta[1]), e_lo, e_hi)
    bias = Estimate(float(theta[2]), bias_of(b_lo), bias_of(b_hi))
    return beta, eps, bias


def margin_bands(margins: np.ndarray, choices: Sequence[Choice | None], level: float) -> tuple[MarginBand, ...]:
    size = np.abs(margins)
    edges = np.quantile(size, [0.0, 1 / 3, 2 / 3, 1.0]) if len(size) >= 9 else np.array([size.min(), size.max()])
    out = []
    for j in range(len(edges) - 1):
        lo, hi = float(edges[j]), float(edges[j + 1])
        last = j == len(edges) - 2
        mask = (size >= lo) & ((size <= hi) if last else (size < hi))
        idx = [int(i) for i in np.flatnonzero(mask)]
        if not idx:
            continue
        equal = sum(choices[i] is Choice.EQUAL for i in idx)
        cant = sum(choices[i] is None for i in idx)
        out.append(MarginBand(lo, hi, len(idx), wilson(equal, len(idx), level), wilson(cant, len(idx), level)))
    return tuple(out)


_CACHE: OrderedDict[Hashable, TeacherFit] = OrderedDict()
_CACHE_SIZE = 64
_CACHE_LOCK = Lock()


def preset_log_likelihood(judged: Sequence[Judged], p: TeacherParams) -> float:
    """Log-likelihood of the answers under a preset: its choice model for left or right, and its
    nominal equal and can't-tell rates (for independent clips: 2e - e^2 and q^2)."""
    margins = np.array([j.margin for j in judged], dtype=np.float64)
    choices = [j.choice for j in judged]
    skip = p.skip_quantile**2
    equal = (1 - skip) * (2 * p.equal_quantile - p.equal_quantile**2)
    strict = 1.0 - skip - equal
    if math.isinf(p.beta):
        s = np.where(margins > 0, 1.0, np.where(margins < 0, 0.0, 0.5))
    else:
        s = 0.5 * (1.0 + np.tanh(0.5 * np.clip(p.beta * margins + p.position_bias, -500, 500)))
    p_left = p.epsilon + (1 - 2 * p.epsilon) * s
    prob = np.array([
        skip if c is None else equal if c is Choice.EQUAL else strict * (pl if c is Choice.FIRST else 1 - pl)
        for c, pl in zip(choices, p_left, strict=True)
    ])  # fmt: skip
    return float(np.log(np.clip(prob, 1e-6, 1.0)).sum())


def closest_preset(judged: Sequence[Judged], presets: dict[str, TeacherParams]) -> str | None:
    """The preset under which the answers are most likely (ties: the first listed)."""
    scored = {name: preset_log_likelihood(judged, p) for name, p in presets.items() if p.gamma == 1.0}
    return max(scored, key=lambda n: scored[n]) if scored and judged else None


def fit_teacher(judged: Sequence[Judged], level: float = 0.95) -> TeacherFit | None:
    """The fit of one teacher's answered pairs; None if there is none. A fit of the same answers
    is remembered, so a page that polls its Teachers card costs one fit per new answer."""
    if not judged:
        return None
    key = (*((j.margin, None if j.choice is None else j.choice.value) for j in judged), level)
    return cached(key, lambda: _fit(judged, level))


def cached(key: Hashable, fit: Callable[[], TeacherFit]) -> TeacherFit:
    """The fit remembered under ``key`` (the answers and the level), else ``fit()`` remembered."""
    with _CACHE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
    out = fit()
    with _CACHE_LOCK:
        _CACHE[key] = out
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return out


def _fit(judged: Sequence[Judged], level: float) -> TeacherFit:
    margins = np.array([j.margin for j in judged], dtype=np.float64)
    choices = [j.choice for j in judged]
    strict = np.array([c in (Choice.FIRST, Choice.SECOND) for c in choices])
    first = np.array([c is Choice.FIRST for c in choices])
    n, n_strict = len(judged), int(strict.sum())
    decided = strict & (margins != 0)
    agreement = None
    if decided.any():
        right = int(np.sum(first[decided] == (margins[decided] > 0)))
        agreement = wilson(right, int(decided.sum()), level)
    beta = eps = bias = None
    if n_strict >= MIN_STRICT:
        beta, eps, bias = choice_estimates(_Likelihood(margins[strict], first[strict]), level)
    return TeacherFit(
        answers=n,
        strict=n_strict,
        agreement=agreement,
        beta=beta,
        epsilon=eps,
        position_bias=bias,
        equal_rate=wilson(sum(c is Choice.EQUAL for c in choices), n, level),
        cant_tell_rate=wilson(sum(c is None for c in choices), n, level),
        by_margin=margin_bands(margins, choices, level),
        level=level,
        closest=closest_preset(judged, TEACHER_PRESETS),
    )
