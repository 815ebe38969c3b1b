"""How noisy is a teacher who ranks? ``noise_fit.py``'s three parameters, fitted to rankings.

The simulated teacher ranks k clips by their returns perturbed with Gumbel noise of scale
1 / beta, which is Plackett-Luce with strengths exp(beta R); a position bias adds ``bias`` to
the utility of the clip shown first; then it swaps each pair of adjacent tiers with probability
eps, from the top down. So an observed ranking of T tiers has the probability

    sum over swap patterns s in {0, 1}^(T-1) of  eps^|s| (1 - eps)^(T-1-|s|) PL(undo_s(observed))

where PL of a tiered order sums Plackett-Luce over the orders within each tier. Which clips a
teacher calls equal is taken as given here (their rate is reported beside the fit, as for pairs).
For two clips this is the pair model exactly: (1 - eps) s + eps (1 - s) = eps + (1 - 2 eps) s.

The rates and the agreement with the oracle are read from the ranking's pairwise expansion,
the comparisons the learner trains on: a pair of clips in one tier is "equal", and a ranking's
"can't tell" is one answer.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from backend.learner.feedback import Choice
from backend.teachers.noise_fit import (
    MIN_STRICT,
    ChoiceModel,
    Judged,
    TeacherFit,
    cached,
    choice_estimates,
    margin_bands,
    median_margin,
    wilson,
)
from backend.teachers.simulated import TEACHER_PRESETS, TeacherParams

Tiers = tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class JudgedRanking:
    """One answered ranking whose clips' true returns are known."""

    returns: tuple[float, ...]
    """True return of each clip, in the order shown (position 0 first)."""
    order: Tiers | None
    """Clip positions, best tier first (a tier's clips are tied); None is can't tell."""


def pairwise(judged: Sequence[JudgedRanking]) -> list[Judged]:
    """Every ranking as its clip pairs (i shown before j): first or second by tier, equal within
    one tier, None for every pair of a can't-tell answer."""
    out = []
    for r in judged:
        tier = {pos: t for t, members in enumerate(r.order or ()) for pos in members}
        for i, j in itertools.combinations(range(len(r.returns)), 2):
            margin = r.returns[i] - r.returns[j]
            if r.order is None:
                choice = None
            elif tier[i] == tier[j]:
                choice = Choice.EQUAL
            else:
                choice = Choice.FIRST if tier[i] < tier[j] else Choice.SECOND
            out.append(Judged(margin, choice))
    return out


def simulated_rankings(params: TeacherParams, n: int, k: int, seed: int, spread: float = 200.0) -> list[JudgedRanking]:
    """n rankings of k clips with true returns drawn uniformly from [0, spread], answered by a
    simulated teacher with these parameters (``noise_fit.simulated_pairs`` for rankings)."""
    from backend.learner.config import FeedbackKind
    from backend.learner.feedback import CantTell, RankingResponse
    from backend.teachers.simulated import SimulatedTeacher

    returns_seed, teacher_seed = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(returns_seed)
    teacher = SimulatedTeacher(params, seed=int(teacher_seed.generate_state(1)[0]))
    out = []
    for _ in range(n):
        r = tuple(float(x) for x in rng.uniform(0.0, spread, size=k))
        response = teacher.respond(FeedbackKind.RANKING, list(r))
        assert isinstance(response, RankingResponse | CantTell)
        out.append(JudgedRanking(r, None if isinstance(response, CantTell) else response.order))
    return out


def _undo(order: Tiers, pattern: Sequence[int]) -> list[tuple[int, ...]]:
    """The tiers before the teacher's swaps of this pattern (each adjacent swap undone, last first)."""
    tiers = list(order)
    for i in reversed(range(len(tiers) - 1)):
        if pattern[i]:
            tiers[i], tiers[i + 1] = tiers[i + 1], tiers[i]
    return tiers


def _candidates(order: Tiers) -> Iterator[tuple[int, list[int]]]:
    """(swaps, a strict order) for every latent order the observed ranking can come from."""
    for pattern in itertools.product((0, 1), repeat=len(order) - 1):
        pre = _undo(order, pattern)
        for perms in itertools.product(*(itertools.permutations(t) for t in pre)):
            yield sum(pattern), [pos for tier in perms for pos in tier]


class _Group:
    """The candidates of the rankings of one size k, as arrays."""

    def __init__(self, rankings: Sequence[JudgedRanking], scale: float) -> None:
        orders, owner, swaps, slots = [], [], [], []
        d = np.array([np.asarray(r.returns) - np.mean(r.returns) for r in rankings], dtype=np.float64) / scale
        for j, r in enumerate(rankings):
            assert r.order is not None
            for m, order in _candidates(r.order):
                orders.append(order)
                owner.append(j)
                swaps.append(m)
                slots.append(len(r.order) - 1)
        self.orders = np.array(orders, dtype=np.int64)
        self.owner = np.array(owner, dtype=np.int64)
        self.m = np.array(swaps, dtype=np.float64)
        self.n = np.array(slots, dtype=np.float64)
        self.starts = np.flatnonzero(np.r_[True, self.owner[1:] != self.owner[:-1]])
        self.d = np.take_along_axis(d[self.owner], self.orders, axis=1)  # (C, k): margins in order
        self.first = (self.orders == 0).astype(np.float64)  # the clip shown first, where it is ranked
        k = self.orders.shape[1]
        self.lower = np.tril(np.ones((k, k)))  # [i, l] = 1 where l <= i

    def nll(self, beta: float, eps: float, bias: float) -> tuple[float, np.ndarray]:
        u = beta * self.d + bias * self.first
        tail = np.logaddexp.accumulate(u[:, ::-1], axis=1)[:, ::-1]  # log sum_{j >= i} exp(u_j)
        log_pl = np.sum(u - tail, axis=1)
        # d log PL / d u_i = 1 - sum_{l <= i} exp(u_i - tail_l)
        dlog = 1.0 - np.sum(np.exp(np.minimum(u[:, :, None] - tail[:, None, :], 0.0)) * self.lower, axis=2)
        m, n = self.m, self.n
        with np.errstate(divide="ignore"):  # a weight of 0 (eps = 0 and a swap) is a log of -inf
            log_w = m * np.log(eps) + (n - m) * np.log1p(-eps) if eps > 0 else np.where(m > 0, -np.inf, 0.0)
        joint = log_w + log_pl
        top = np.maximum.reduceat(joint, self.starts)  # finite: the unswapped candidate has w > 0
        e = np.exp(joint - top[self.owner])
        total = np.add.reduceat(e, self.starts)
        log_p = np.log(total) + top
        nll = -float(np.sum(log_p))
        share = e / total[self.owner]  # each candidate's share of its ranking's probability
        g_beta = np.add.reduceat(share * np.sum(dlog * self.d, axis=1), self.starts)
        g_bias = np.add.reduceat(share * np.sum(dlog * self.first, axis=1), self.starts)
        # d log P / d eps = sum_c w'_c PL_c / P, with w'_c = dw/deps, which is nonzero where w is 0
        dw = np.where(m > 0, m * eps ** np.maximum(m - 1, 0) * (1.0 - eps) ** (n - m), 0.0) - np.where(
            n - m > 0, (n - m) * eps**m * (1.0 - eps) ** np.maximum(n - m - 1, 0), 0.0
        )
        g_eps = np.add.reduceat(dw * np.exp(np.minimum(log_pl - log_p[self.owner], 50.0)), self.starts)
        return nll, -np.array([float(np.sum(g_beta)) * beta, float(np.sum(g_eps)), float(np.sum(g_bias))])


class RankingLikelihood(ChoiceModel):
    """The rankings of two or more tiers: Plackett-Luce on the return with a position bias and
    eps-swaps of adjacent tiers, in theta = (log beta~, eps, bias) as for pairs."""

    grid = 11  # each evaluation costs ~10x a pair's; brentq still finds each end exactly

    def __init__(self, rankings: Sequence[JudgedRanking]) -> None:
        self.scale = median_margin(np.array([j.margin for j in pairwise(rankings)], dtype=np.float64))
        by_k: dict[int, list[JudgedRanking]] = {}
        for r in rankings:
            by_k.setdefault(len(r.returns), []).append(r)
        self.groups = [_Group(rs, self.scale) for rs in by_k.values()]

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        u, eps, bias = (float(x) for x in theta)
        nll, grad = 0.0, np.zeros(3)
        for g in self.groups:
            a, b = g.nll(math.exp(u), eps, bias)
            nll, grad = nll + a, grad + b
        return nll, grad


def _strict(judged: Sequence[JudgedRanking]) -> list[JudgedRanking]:
    return [r for r in judged if r.order is not None and len(r.order) >= 2]


def ranking_log_likelihood(
    judged: Sequence[JudgedRanking], p: TeacherParams, lik: RankingLikelihood | None = None
) -> float:
    """Log-likelihood of the rankings under a preset: its choice model for the order, and its
    nominal can't-tell rate (q^k: no clip above the quantile) and tie rate per adjacent pair.
    ``lik``: the choice model of their strict rankings, if already built."""
    strict = _strict(judged)
    ll = 0.0
    if strict:
        lik = lik or RankingLikelihood(strict)
        beta = lik.bounds[0][1] if math.isinf(p.beta) else math.log(max(p.beta * lik.scale, 1e-300))
        ll -= lik(np.array([beta, p.epsilon, p.position_bias]))[0]
    tie = 2 * p.equal_quantile - p.equal_quantile**2
    for r in judged:
        k = len(r.returns)
        skip = p.skip_quantile**k
        if r.order is None:
            ll += math.log(max(skip, 1e-6))
            continue
        merges = k - len(r.order)
        ll += (
            math.log(max(1 - skip, 1e-6))
            + merges * math.log(max(tie, 1e-6))
            + (k - 1 - merges) * math.log(max(1 - tie, 1e-6))
        )
    return ll


def fit_rankings(judged: Sequence[JudgedRanking], level: float = 0.95) -> TeacherFit | None:
    """The fit of one teacher's answered rankings; None if there is none. ``answers`` counts
    rankings, ``strict`` those of two or more tiers; the rates and the agreement are over clip
    pairs, except can't tell, which is a share of rankings."""
    if not judged:
        return None
    key = ("ranking", *((r.returns, r.order) for r in judged), level)
    return cached(key, lambda: _fit(judged, level))


def _fit(judged: Sequence[JudgedRanking], level: float) -> TeacherFit:
    pairs = pairwise(judged)
    margins = np.array([j.margin for j in pairs], dtype=np.float64)
    choices = [j.choice for j in pairs]
    decided = [(m, c) for m, c in zip(margins, choices, strict=True) if m != 0 and c in (Choice.FIRST, Choice.SECOND)]
    agreement = None
    if decided:
        right = sum((c is Choice.FIRST) == (m > 0) for m, c in decided)
        agreement = wilson(right, len(decided), level)
    strict = _strict(judged)
    lik = RankingLikelihood(strict) if strict else None  # one for the fit and every preset
    beta = eps = bias = None
    if lik is not None and len(strict) >= MIN_STRICT:
        beta, eps, bias = choice_estimates(lik, level)
    answered = [c for c in choices if c is not None]
    scored = {n: ranking_log_likelihood(judged, p, lik) for n, p in TEACHER_PRESETS.items() if p.gamma == 1.0}
    return TeacherFit(
        answers=len(judged),
        strict=len(strict),
        agreement=agreement,
        beta=beta,
        epsilon=eps,
        position_bias=bias,
        equal_rate=wilson(sum(c is Choice.EQUAL for c in answered), max(len(answered), 1), level),
        cant_tell_rate=wilson(sum(r.order is None for r in judged), len(judged), level),
        by_margin=margin_bands(margins, choices, level),
        level=level,
        closest=max(scored, key=lambda n: scored[n]) if scored else None,
        kind="ranking",
    )
