"""Each teacher's answers measured against the true returns, as the Teachers card shows them:
the fitted noise model (``backend/teachers/noise_fit.py`` for pairs, ``ranking_fit.py`` for
rankings) and the score on gold queries (``backend/learner/gold.py``) in the API's shape.

Infinite ends become null, since JSON has no infinity: a beta of null is a teacher who never went
against the return by more than the fit can tell from "always".
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel
from sqlalchemy.orm import Session

from backend.learner.config import FeedbackKind
from backend.learner.feedback import (
    CantTell,
    PreferenceResponse,
    RankingResponse,
    ResponseError,
    response_from_json,
)
from backend.learner.gold import gold_score
from backend.teachers.noise_fit import Estimate, Judged, MarginBand, TeacherFit, fit_teacher, wilson
from backend.teachers.ranking_fit import JudgedRanking, fit_rankings
from storage.teachers import AnsweredQuery, answered_queries


class EstimateOut(BaseModel):
    value: float | None
    """The maximum-likelihood value (a rate: the observed share); null: infinite."""
    low: float | None
    """Lower end of the interval; null: no lower end."""
    high: float | None
    """Upper end of the interval; null: no upper end."""


class MarginBandOut(BaseModel):
    margin_low: float
    """The band's smallest |true return difference| between the two clips."""
    margin_high: float
    answers: int
    equal: EstimateOut
    cant_tell: EstimateOut


class TeacherFitOut(BaseModel):
    """A teacher's answers against the true returns, fitted with B-Pref's teacher model: for
    pairs, P(left) = epsilon + (1 - 2 epsilon) sigmoid(beta (R_left - R_right) + position_bias);
    for rankings, Plackett-Luce on beta R (position_bias added to the first clip shown) with each
    pair of adjacent tiers swapped with probability epsilon. Intervals are profile-likelihood
    intervals (rates: Wilson) at ``level``."""

    kind: Literal["preference", "ranking"] = "preference"
    """What was fitted: answered pairs, or answered rankings."""
    answers: int
    """Answered pairs (or rankings) with known returns, can't tell included."""
    strict: int
    """Of them, left or right better (rankings: of two or more tiers): what beta, epsilon and
    the bias are fitted to."""
    level: float
    agreement: EstimateOut | None
    """Share of strict answers that pick the clip of higher true return (the oracle's answer);
    for rankings, of the clip pairs ranked apart."""
    beta: EstimateOut | None
    """Rationality per unit of return; null below 10 strict answers."""
    epsilon: EstimateOut | None
    """Share of answers flipped whatever the margin."""
    position_bias: EstimateOut | None
    """Log-odds in favour of the left clip at equal returns (positive: favours the left)."""
    equal_rate: EstimateOut
    """Share of answers that are "equal" (rankings: of the clip pairs ranked in one tier)."""
    cant_tell_rate: EstimateOut
    by_margin: list[MarginBandOut]
    """Equal and can't-tell rates by tercile of |true return difference|."""
    closest_preset: str | None = None
    """The simulated teacher (``ailp oracle --teacher``) these answers are most likely under:
    oracle, stochastic, mistake, skip or equal (myopic needs per-step rewards, so is left out)."""


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def estimate_out(e: Estimate) -> EstimateOut:
    return EstimateOut(value=_finite(e.value), low=_finite(e.low), high=_finite(e.high))


def fit_out(fit: TeacherFit) -> TeacherFitOut:
    def opt(e: Estimate | None) -> EstimateOut | None:
        return None if e is None else estimate_out(e)

    return TeacherFitOut(
        kind=fit.kind,
        answers=fit.answers,
        strict=fit.strict,
        level=fit.level,
        agreement=opt(fit.agreement),
        beta=opt(fit.beta),
        epsilon=opt(fit.epsilon),
        position_bias=opt(fit.position_bias),
        equal_rate=estimate_out(fit.equal_rate),
        cant_tell_rate=estimate_out(fit.cant_tell_rate),
        by_margin=[_band_out(b) for b in fit.by_margin],
        closest_preset=fit.closest,
    )


def _band_out(b: MarginBand) -> MarginBandOut:
    return MarginBandOut(
        margin_low=b.low,
        margin_high=b.high,
        answers=b.answers,
        equal=estimate_out(b.equal),
        cant_tell=estimate_out(b.cant_tell),
    )


class GoldOut(BaseModel):
    """A teacher's answers to the run's gold queries (clips whose better one the true return
    tells with a clear margin), scored as the share of clip pairs ordered right."""

    answered: int
    """Gold answers scored (can't tell is not scored)."""
    cant_tell: int
    accuracy: EstimateOut | None
    """Mean score with its Wilson interval (over answers, each counted as its score); null
    before any scored answer."""


def _gold_out(answers: list[AnsweredQuery]) -> GoldOut | None:
    scores, cant = [], 0
    for a in answers:
        try:
            score = gold_score(response_from_json(a.response), a.returns)
        except ResponseError:
            continue
        if score is None:
            cant += 1
        else:
            scores.append(score)
    if not scores and not cant:
        return None
    accuracy = None
    if scores:
        e = wilson(round(sum(scores)), len(scores))
        accuracy = EstimateOut(value=sum(scores) / len(scores), low=e.low, high=e.high)
    return GoldOut(answered=len(scores), cant_tell=cant, accuracy=accuracy)


def _fit(answers: list[AnsweredQuery]) -> TeacherFit | None:
    """The fit of one teacher's pairs, or of their rankings where they ranked more (a run asks
    one kind); ratings are not fitted."""
    pairs: list[Judged] = []
    rankings: list[JudgedRanking] = []
    for a in answers:
        try:
            response = response_from_json(a.response)
        except ResponseError:  # checked when it was stored; an unreadable one says nothing here
            continue
        if a.kind == FeedbackKind.PREFERENCE.value and len(a.returns) == 2:
            margin = a.returns[0] - a.returns[1]
            if isinstance(response, CantTell):
                pairs.append(Judged(margin, None))
            elif isinstance(response, PreferenceResponse):
                pairs.append(Judged(margin, response.choice))
        elif a.kind == FeedbackKind.RANKING.value:
            if isinstance(response, CantTell):
                rankings.append(JudgedRanking(tuple(a.returns), None))
            elif isinstance(response, RankingResponse) and len(a.returns) == sum(map(len, response.order)):
                rankings.append(JudgedRanking(tuple(a.returns), response.order))
    return fit_rankings(rankings) if len(rankings) > len(pairs) else fit_teacher(pairs)


def teacher_measures(session: Session, run_id: int) -> tuple[dict[int, TeacherFitOut], dict[int, GoldOut]]:
    """Per teacher (user id) of the run: the fit of their answers (gold ones included: their
    returns are known like any other's), and their score on gold queries. One read."""
    fits, gold = {}, {}
    for user_id, answers in answered_queries(session, run_id).items():
        fit = _fit(answers)
        if fit is not None:
            fits[user_id] = fit_out(fit)
        score = _gold_out([a for a in answers if a.gold])
        if score is not None:
            gold[user_id] = score
    return fits, gold
