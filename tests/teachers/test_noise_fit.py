"""The fit of a teacher's noise recovers the beta, epsilon and position bias of simulated teachers
whose values are known, with intervals that cover them about as often as they claim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from backend.learner.config import FeedbackKind
from backend.learner.feedback import Choice, PreferenceResponse
from backend.teachers import SimulatedTeacher, TeacherParams
from backend.teachers.noise_fit import MIN_STRICT, Estimate, Judged, fit_teacher, simulated_pairs, wilson


def answers(params: TeacherParams, n: int, seed: int, spread: float = 200.0) -> list[Judged]:
    return simulated_pairs(params, n, seed, spread)


def covers(e: Estimate | None, truth: float) -> bool:
    assert e is not None
    return e.low <= truth <= e.high


SETTINGS = [
    TeacherParams(beta=0.05),
    TeacherParams(beta=0.05, epsilon=0.1, position_bias=1.0),
    TeacherParams(epsilon=0.2),
    TeacherParams(beta=0.02, position_bias=-0.8),
]


@pytest.mark.parametrize("params", SETTINGS, ids=lambda p: f"beta={p.beta},eps={p.epsilon},bias={p.position_bias}")
def test_the_fit_recovers_a_simulated_teacher_within_its_intervals(params: TeacherParams) -> None:
    fit = fit_teacher(answers(params, 300, seed=7))
    assert fit is not None and fit.strict == 300
    assert covers(fit.beta, params.beta) and covers(fit.epsilon, params.epsilon)
    assert covers(fit.position_bias, params.position_bias)
    # Not vacuous: the intervals are bounded where the answers can bound them.
    assert fit.epsilon is not None and fit.epsilon.high < 0.35
    assert fit.beta is not None and fit.beta.low > 0.005


def test_an_oracle_has_no_upper_beta_and_no_mistakes() -> None:
    fit = fit_teacher(answers(TeacherParams(), 150, seed=1))
    assert fit is not None and fit.beta is not None and fit.epsilon is not None and fit.agreement is not None
    assert fit.beta.high == math.inf and fit.beta.value == math.inf
    assert fit.epsilon.low == 0.0 and fit.epsilon.high < 0.03
    assert fit.agreement.value == 1.0


def test_a_left_leaning_teacher_is_told_from_an_unbiased_one() -> None:
    biased = fit_teacher(answers(TeacherParams(beta=0.03, position_bias=1.5), 300, seed=3))
    fair = fit_teacher(answers(TeacherParams(beta=0.03), 300, seed=3))
    assert biased is not None and biased.position_bias is not None and biased.position_bias.low > 0
    assert fair is not None and fair.position_bias is not None and fair.position_bias.low < 0 < fair.position_bias.high


def test_the_intervals_cover_the_truth_about_as_often_as_they_claim() -> None:
    """40 teachers with the same (beta, epsilon, bias): each 95 % interval covers its true value
    in at least 80 % of them (the profile likelihood is approximate at 150 answers; a fit whose
    intervals were too narrow by half would cover about 70 %)."""
    params = TeacherParams(beta=0.05, epsilon=0.1, position_bias=0.5)
    hits = np.zeros(3)
    for seed in range(40):
        fit = fit_teacher(answers(params, 150, seed=100 + seed))
        assert fit is not None
        hits += [covers(fit.beta, 0.05), covers(fit.epsilon, 0.1), covers(fit.position_bias, 0.5)]
    assert (hits / 40 >= 0.8).all(), hits / 40


def test_equal_and_cant_tell_are_rates_by_margin_and_stay_out_of_the_choice_model() -> None:
    """An equal teacher ties close pairs: its equal rate is highest in the band of smallest
    margins; can't tell is counted and never fitted."""
    judged = answers(TeacherParams(equal_quantile=0.1), 300, seed=5)
    judged += [Judged(5.0, None)] * 30
    fit = fit_teacher(judged)
    assert fit is not None and len(fit.by_margin) == 3
    assert fit.answers == 330 and fit.strict == sum(j.choice in (Choice.FIRST, Choice.SECOND) for j in judged)
    assert fit.cant_tell_rate.value == pytest.approx(30 / 330)
    small, _, large = fit.by_margin
    assert small.equal.value > 0.2 and large.equal.value == 0.0
    assert small.high <= large.low
    assert sum(b.answers for b in fit.by_margin) == 330


def test_too_few_strict_answers_give_rates_and_no_model() -> None:
    judged = [Judged(10.0, Choice.FIRST)] * (MIN_STRICT - 1) + [Judged(3.0, Choice.EQUAL)]
    fit = fit_teacher(judged)
    assert fit is not None and fit.beta is None and fit.epsilon is None and fit.position_bias is None
    assert fit.equal_rate.value == pytest.approx(1 / MIN_STRICT)
    assert fit_teacher([]) is None


def test_wilson_matches_its_textbook_values() -> None:
    e = wilson(8, 10)  # Wilson (1927) 95 %: 0.490 to 0.943
    assert (round(e.low, 3), round(e.high, 3)) == (0.49, 0.943)
    assert wilson(0, 20).low == 0.0 and wilson(20, 20).high == 1.0


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"beta": 0.0}, "beta"),
        ({"epsilon": 0.6}, "epsilon"),
        ({"gamma": float("nan")}, "gamma"),
        ({"position_bias": 0.5}, "position_bias"),
    ],
)
def test_teacher_params_out_of_range_name_their_field(kw: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        TeacherParams(**kw)


def test_a_position_bias_moves_equal_returns_to_the_left() -> None:
    teacher = SimulatedTeacher(TeacherParams(beta=0.1, position_bias=1.0), seed=0)
    picks = [teacher.respond(FeedbackKind.PREFERENCE, [50.0, 50.0 + 1e-9]) for _ in range(2000)]
    left = sum(isinstance(p, PreferenceResponse) and p.choice is Choice.FIRST for p in picks) / 2000
    assert left == pytest.approx(1 / (1 + math.exp(-1.0)), abs=0.03)


@pytest.mark.parametrize("preset", ["oracle", "stochastic", "mistake", "skip", "equal"])
def test_each_preset_is_the_closest_preset_to_its_own_answers(preset: str) -> None:
    from backend.teachers import TEACHER_PRESETS

    fit = fit_teacher(answers(TEACHER_PRESETS[preset], 300, seed=11, spread=200.0))
    assert fit is not None and fit.closest == preset
