"""The fit of a ranking teacher's noise: Plackett-Luce with a position bias and swaps of adjacent
tiers recovers simulated teachers' beta, epsilon and bias, and is the pair fit for two clips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from backend.learner.config import FeedbackKind
from backend.learner.feedback import Choice, RankingResponse
from backend.teachers import TEACHER_PRESETS, SimulatedTeacher, TeacherParams
from backend.teachers.noise_fit import fit_teacher, simulated_pairs
from backend.teachers.ranking_fit import (
    JudgedRanking,
    RankingLikelihood,
    fit_rankings,
    pairwise,
    simulated_rankings,
)
from tests.teachers.test_noise_fit import SETTINGS as PAIR_SETTINGS
from tests.teachers.test_noise_fit import covers

SETTINGS = PAIR_SETTINGS[:3]  # stochastic, stochastic with mistakes and a left bias, an oracle that errs


@pytest.mark.parametrize("params", SETTINGS, ids=lambda p: f"beta={p.beta},eps={p.epsilon},bias={p.position_bias}")
def test_the_fit_recovers_a_simulated_ranking_teacher_within_its_intervals(params: TeacherParams) -> None:
    fit = fit_rankings(simulated_rankings(params, 150, k=4, seed=7))
    assert fit is not None and fit.answers == 150 and fit.strict == 150
    assert covers(fit.beta, params.beta) and covers(fit.epsilon, params.epsilon)
    assert covers(fit.position_bias, params.position_bias)
    assert fit.epsilon is not None and fit.epsilon.high < 0.35
    assert fit.beta is not None and fit.beta.low > 0.005


def test_a_ranking_of_two_clips_is_fitted_as_the_pair_it_is() -> None:
    pairs = simulated_pairs(TeacherParams(beta=0.05, epsilon=0.1, position_bias=0.8), 200, seed=3)
    tiers = {Choice.FIRST: ((0,), (1,)), Choice.SECOND: ((1,), (0,)), Choice.EQUAL: ((0, 1),)}
    rankings = [JudgedRanking((100.0 + p.margin, 100.0), None if p.choice is None else tiers[p.choice]) for p in pairs]
    as_pairs, as_rankings = fit_teacher(pairs), fit_rankings(rankings)
    assert as_pairs is not None and as_rankings is not None
    for name in ("beta", "epsilon", "position_bias"):
        a, b = getattr(as_pairs, name), getattr(as_rankings, name)
        assert (a.value, a.low, a.high) == pytest.approx((b.value, b.low, b.high), rel=1e-4, abs=1e-6), name


def test_the_gradient_is_the_likelihoods() -> None:
    rankings = simulated_rankings(TeacherParams(beta=0.05, epsilon=0.1, position_bias=0.8), 80, k=4, seed=1)
    lik = RankingLikelihood([r for r in rankings if r.order is not None and len(r.order) >= 2])
    for theta in ([0.0, 0.1, 0.5], [1.0, 0.3, -0.4], [3.0, 0.05, 2.0]):
        x = np.array(theta)
        grad = lik(x)[1]
        err = optimize.check_grad(lambda t: lik(t)[0], lambda t: lik(t)[1], x, epsilon=1e-7)
        assert err < 1e-4 * max(1.0, float(np.linalg.norm(grad))), theta


def test_an_oracle_ranks_with_no_upper_beta_and_no_swaps() -> None:
    fit = fit_rankings(simulated_rankings(TeacherParams(), 100, k=4, seed=2))
    assert fit is not None and fit.beta is not None and fit.epsilon is not None and fit.agreement is not None
    assert fit.beta.high == math.inf and fit.epsilon.low == 0.0 and fit.epsilon.high < 0.03
    assert fit.agreement.value == 1.0


def test_a_ranking_expands_to_its_clip_pairs_with_ties_and_cant_tell() -> None:
    ranked = JudgedRanking((10.0, 30.0, 20.0), ((1,), (0, 2)))
    got = [(j.margin, j.choice) for j in pairwise([ranked, JudgedRanking((1.0, 2.0), None)])]
    assert got == [(-20.0, Choice.SECOND), (-10.0, Choice.EQUAL), (10.0, Choice.FIRST), (-1.0, None)]


def test_rates_are_over_clip_pairs_and_cant_tell_over_rankings() -> None:
    rankings = [JudgedRanking((10.0, 30.0, 20.0), ((1,), (0, 2)))] * 12 + [JudgedRanking((1.0, 2.0, 3.0), None)] * 4
    fit = fit_rankings(rankings)
    assert fit is not None
    assert fit.cant_tell_rate.value == pytest.approx(4 / 16)
    assert fit.equal_rate.value == pytest.approx(1 / 3)  # one tied pair in each ranking's three
    assert fit.strict == 12 and fit.beta is not None


def test_a_position_bias_moves_the_first_clip_up_a_ranking() -> None:
    teacher = SimulatedTeacher(TeacherParams(beta=0.1, position_bias=1.0), seed=0)
    top = [teacher.respond(FeedbackKind.RANKING, [50.0, 50.0 + 1e-9, 50.0 + 2e-9]) for _ in range(3000)]
    first = sum(isinstance(r, RankingResponse) and r.order[0] == (0,) for r in top) / 3000
    e = math.e
    assert first == pytest.approx(e / (e + 2), abs=0.03)  # Plackett-Luce: exp(1) against 1 and 1


@pytest.mark.parametrize("preset", ["oracle", "stochastic", "mistake", "equal"])
def test_each_preset_is_the_closest_preset_to_its_own_rankings(preset: str) -> None:
    fit = fit_rankings(simulated_rankings(TEACHER_PRESETS[preset], 200, k=4, seed=11))
    assert fit is not None and fit.closest == preset
