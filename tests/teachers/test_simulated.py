import math

import numpy as np
import pytest

from backend.learner.feedback import Label, Query
from backend.learner.trajectory import Trajectory
from backend.teachers import SimulatedTeacher, TeacherParams, make_teacher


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


def _labels(teacher: SimulatedTeacher, a: Trajectory, b: Trajectory, n: int) -> list[Label]:
    teacher.submit_queries([Query(i, a, b) for i in range(n)])
    return [ans.label for ans in teacher.collect_answers()]


def test_oracle_labels_by_true_return() -> None:
    t = make_teacher("oracle", 0)
    hi, lo = _traj([1.0, 1.0]), _traj([0.0, 1.5])
    assert _labels(t, hi, lo, 5) == [Label.FIRST] * 5
    assert _labels(t, lo, hi, 5) == [Label.SECOND] * 5
    assert _labels(t, hi, _traj([2.0, 0.0]), 1) == [Label.EQUAL]


def test_stochastic_teacher_follows_bradley_terry() -> None:
    beta = 0.5
    t = SimulatedTeacher(TeacherParams(beta=beta), seed=1)
    a, b = _traj([2.0]), _traj([0.0])  # R1 - R2 = 2
    labels = _labels(t, a, b, 20_000)
    p_first = np.mean([lab is Label.FIRST for lab in labels])
    expected = 1 / (1 + math.exp(-beta * 2.0))
    assert p_first == pytest.approx(expected, abs=0.015)


def test_mistake_teacher_flips_with_probability_epsilon() -> None:
    t = SimulatedTeacher(TeacherParams(epsilon=0.2), seed=2)
    labels = _labels(t, _traj([5.0]), _traj([0.0]), 20_000)
    assert np.mean([lab is Label.SECOND for lab in labels]) == pytest.approx(0.2, abs=0.015)


def test_myopic_teacher_weighs_recent_steps_more() -> None:
    early, late = _traj([10.0, 0.0, 0.0, 0.0]), _traj([0.0, 0.0, 0.0, 9.0])
    assert _labels(make_teacher("oracle", 0), early, late, 1) == [Label.FIRST]
    myopic = SimulatedTeacher(TeacherParams(gamma=0.5), seed=0)
    assert myopic.judged_return(early) == pytest.approx(10.0 * 0.5**3)
    assert _labels(myopic, early, late, 1) == [Label.SECOND]


def test_skip_and_equal_thresholds() -> None:
    skip = SimulatedTeacher(TeacherParams(skip_threshold=5.0), seed=0)
    assert _labels(skip, _traj([4.0]), _traj([1.0]), 1) == [Label.SKIP]
    assert _labels(skip, _traj([6.0]), _traj([1.0]), 1) == [Label.FIRST]
    equal = SimulatedTeacher(TeacherParams(equal_threshold=1.0), seed=0)
    assert _labels(equal, _traj([4.5]), _traj([4.0]), 1) == [Label.EQUAL]
    assert _labels(equal, _traj([5.5]), _traj([4.0]), 1) == [Label.FIRST]


def test_unknown_teacher_is_an_error() -> None:
    with pytest.raises(ValueError, match="unknown teacher"):
        make_teacher("psychic", 0)
