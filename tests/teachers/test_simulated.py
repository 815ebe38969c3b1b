import math

import numpy as np
import pytest

from backend.envs import make_env
from backend.learner.config import FeedbackKind
from backend.learner.feedback import (
    CantTell,
    Choice,
    PreferenceResponse,
    Query,
    RankingResponse,
    RatingResponse,
    Response,
    check_response,
)
from backend.learner.rollout import rollout
from backend.learner.trajectory import Trajectory
from backend.teachers import TEACHER_PRESETS, SimulatedTeacher, TeacherParams, make_teacher

FIRST, SECOND, EQUAL = (PreferenceResponse(c) for c in Choice)
SKIP = CantTell()


def _traj(rewards: list[float]) -> Trajectory:
    t = len(rewards)
    z = np.zeros((t, 1), dtype=np.float32)
    return Trajectory(
        obs=z,
        actions=z,
        next_obs=z,
        rewards=np.array(rewards, dtype=np.float64),
        successes=np.zeros(t, bool),
        terminated=np.zeros(t, bool),
        qpos=np.zeros((t + 1, 1)),
        qvel=np.zeros((t + 1, 1)),
    )


def _labels(teacher: SimulatedTeacher, a: Trajectory, b: Trajectory, n: int) -> list[Response]:
    teacher.submit_queries([Query(i, (a, b)) for i in range(n)])
    return [ans.response for ans in teacher.collect_answers()]


def test_oracle_labels_by_true_return() -> None:
    t = make_teacher("oracle", 0)
    hi, lo = _traj([1.0, 1.0]), _traj([0.0, 1.5])
    assert _labels(t, hi, lo, 5) == [FIRST] * 5
    assert _labels(t, lo, hi, 5) == [SECOND] * 5
    assert _labels(t, hi, _traj([2.0, 0.0]), 1) == [EQUAL]


def test_stochastic_teacher_follows_bradley_terry() -> None:
    beta = 0.5
    t = SimulatedTeacher(TeacherParams(beta=beta), seed=1)
    a, b = _traj([2.0]), _traj([0.0])  # R1 - R2 = 2
    labels = _labels(t, a, b, 20_000)
    p_first = np.mean([lab == FIRST for lab in labels])
    expected = 1 / (1 + math.exp(-beta * 2.0))
    assert p_first == pytest.approx(expected, abs=0.015)


def test_mistake_teacher_flips_with_probability_epsilon() -> None:
    t = SimulatedTeacher(TeacherParams(epsilon=0.2), seed=2)
    labels = _labels(t, _traj([5.0]), _traj([0.0]), 20_000)
    assert np.mean([lab == SECOND for lab in labels]) == pytest.approx(0.2, abs=0.015)


def test_myopic_teacher_weighs_recent_steps_more() -> None:
    early, late = _traj([10.0, 0.0, 0.0, 0.0]), _traj([0.0, 0.0, 0.0, 9.0])
    assert _labels(make_teacher("oracle", 0), early, late, 1) == [FIRST]
    myopic = SimulatedTeacher(TeacherParams(gamma=0.5), seed=0)
    assert myopic.judged_return(early) == pytest.approx(10.0 * 0.5**3)
    assert _labels(myopic, early, late, 1) == [SECOND]


def test_skip_and_equal_thresholds_are_relative_to_the_returns_seen() -> None:
    skip = SimulatedTeacher(TeacherParams(skip_quantile=0.3), seed=0)
    for r in range(10):  # returns 0..9 seen; the 0.3 quantile lies at 3
        _labels(skip, _traj([float(r)]), _traj([float(r)]), 1)
    assert _labels(skip, _traj([1.0]), _traj([2.0]), 1) == [SKIP]
    assert _labels(skip, _traj([6.0]), _traj([1.0]), 1) == [FIRST]
    # The same teacher on returns shifted by -1000 (point-reach's are all negative) answers alike.
    shifted = SimulatedTeacher(TeacherParams(skip_quantile=0.3), seed=0)
    for r in range(10):
        _labels(shifted, _traj([r - 1000.0]), _traj([r - 1000.0]), 1)
    assert _labels(shifted, _traj([-999.0]), _traj([-998.0]), 1) == [SKIP]
    equal = SimulatedTeacher(TeacherParams(equal_quantile=0.1), seed=0)
    equal.seen.extend(float(r) for r in range(101))  # returns 0..100 seen: a tenth is 10 apart
    assert _labels(equal, _traj([50.0]), _traj([50.5]), 1) == [EQUAL]
    assert _labels(equal, _traj([5.5]), _traj([95.0]), 1) == [SECOND]


def _round(task: str, n: int, seed: int) -> list[Trajectory]:
    """``n`` episodes of a random policy: the spread of returns a first round would see."""
    env = make_env(task, seed)
    rng = np.random.default_rng(seed)
    return [rollout(env, lambda o: rng.uniform(-1, 1, env.act_dim)) for _ in range(n)]


@pytest.mark.parametrize("task", ["point-reach", "button-press"])
def test_each_preset_answers_a_round_at_the_rate_it_documents(task: str) -> None:
    """Rates from ``TEACHER_PRESETS``' docstring, for pairs drawn from a round of random-policy
    episodes (not quite independent: a pair's clips share the pool), within the binomial
    noise of 600 pairs."""
    trajs = _round(task, 40, seed=3)
    rng = np.random.default_rng(0)
    pairs = [tuple(rng.choice(len(trajs), 2, replace=False)) for _ in range(600)]
    oracle = make_teacher("oracle", 0)
    for name, teacher_rate in [("skip", 0.09), ("equal", 0.0975), ("mistake", 0.1)]:
        t, o = make_teacher(name, 1), make_teacher("oracle", 1)
        for traj in trajs:  # the teacher has seen the round's clips before it answers
            t.seen.append(t.judged_return(traj))
        got = [
            t.respond(FeedbackKind.PREFERENCE, [t.judged_return(trajs[a]), t.judged_return(trajs[b])]) for a, b in pairs
        ]
        truth = [
            o.respond(FeedbackKind.PREFERENCE, [o.judged_return(trajs[a]), o.judged_return(trajs[b])]) for a, b in pairs
        ]
        if name == "skip":
            rate = np.mean([g == SKIP for g in got])
        elif name == "equal":
            rate = np.mean([g == EQUAL for g in got])
        else:
            rate = np.mean([g != w for g, w in zip(got, truth, strict=True)])
        assert abs(rate - teacher_rate) < 0.05, (name, task, rate)
    assert not any(oracle.respond(FeedbackKind.PREFERENCE, [1.0, 0.0]) == SKIP for _ in range(3))


def _ranked(resp: Response) -> list[int]:
    assert isinstance(resp, RankingResponse)
    return [p for tier in resp.order for p in tier]


def test_every_preset_answers_every_kind_validly() -> None:
    trajs = _round("point-reach", 12, seed=4)
    for name in TEACHER_PRESETS:
        t = make_teacher(name, 0)
        for kind in FeedbackKind:
            k = 2 if kind is FeedbackKind.PREFERENCE else 4
            queries = [Query(i, tuple(trajs[i : i + k]), kind) for i in range(0, 8, 2)]
            t.submit_queries(queries)
            for ans in t.collect_answers():
                check_response(ans.response, kind, k)


def test_the_oracle_ranks_and_rates_by_return() -> None:
    t = make_teacher("oracle", 0)
    returns = [3.0, 9.0, 1.0, 5.0]
    assert _ranked(t.respond(FeedbackKind.RANKING, returns)) == [1, 3, 0, 2]
    t2 = make_teacher("oracle", 0)
    t2.seen.extend([0.0, 10.0])  # the range seen: 0..10, in five bins
    assert t2.respond(FeedbackKind.RATING, returns) == RatingResponse((2, 5, 1, 3))


def test_plackett_luce_rankings_follow_beta() -> None:
    """With beta, P(clip i ranked first) = softmax(beta * R)_i (Plackett-Luce's first choice)."""
    beta, returns = 1.0, [0.0, 1.0, 2.0]
    t = SimulatedTeacher(TeacherParams(beta=beta), seed=5)
    firsts = np.bincount([_ranked(t.respond(FeedbackKind.RANKING, returns))[0] for _ in range(20_000)], minlength=3)
    expect = np.exp(beta * np.array(returns)) / np.exp(beta * np.array(returns)).sum()
    assert np.allclose(firsts / firsts.sum(), expect, atol=0.015)


def test_mistakes_swap_neighbouring_ranks_and_move_ratings_one_step() -> None:
    t = SimulatedTeacher(TeacherParams(epsilon=0.2), seed=6)
    orders = [_ranked(t.respond(FeedbackKind.RANKING, [3.0, 2.0, 1.0])) for _ in range(20_000)]
    assert np.mean([o == [0, 1, 2] for o in orders]) == pytest.approx(0.8**2, abs=0.015)
    assert all(sorted(o) == [0, 1, 2] for o in orders)
    r = SimulatedTeacher(TeacherParams(epsilon=0.2), seed=7)
    scores = []
    for _ in range(20_000):
        r.seen.extend([0.0, 10.0])  # keep the range 0..10 in the history
        scores.append(r.respond(FeedbackKind.RATING, [5.0]))
    values = np.array([s.scores[0] for s in scores if isinstance(s, RatingResponse)])
    assert set(values.tolist()) <= {2, 3, 4}
    assert np.mean(values != 3) == pytest.approx(0.2, abs=0.015)


def test_a_skip_teacher_cannot_tell_a_query_whose_clips_are_all_poor() -> None:
    for kind in FeedbackKind:
        t = SimulatedTeacher(TeacherParams(skip_quantile=0.5), seed=0)
        t.seen.extend([float(r) for r in range(100)])
        k = 2 if kind is FeedbackKind.PREFERENCE else 3
        assert t.respond(kind, [0.0, 1.0, 2.0][:k]) == SKIP
        assert t.respond(kind, [90.0, 1.0, 2.0][:k]) != SKIP


def test_unknown_teacher_is_an_error() -> None:
    with pytest.raises(ValueError, match="unknown teacher"):
        make_teacher("psychic", 0)
