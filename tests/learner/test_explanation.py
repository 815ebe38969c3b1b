"""Each query carries why the learner asked it, made from the reward model of that moment: the
per-step reward of each clip, the predicted answer, and the selection rule's value."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.compose import build_trainer
from backend.learner.config import FeedbackKind, Method
from backend.learner.explanation import MAX_POINTS, explanation_from_json, explanation_to_json
from backend.learner.feedback import Query
from backend.teachers import SimulatedTeacher, TeacherParams
from tests.conftest import tiny_config


class Checking(SimulatedTeacher):
    """Checks each explanation against the learner's own scores when the query arrives (the
    reward model has not moved since it was asked)."""

    def __init__(self) -> None:
        super().__init__(TeacherParams(), seed=0)
        self.trainer: Any = None
        self.queries: list[Query] = []

    def submit_queries(self, queries: Any) -> None:
        for q in queries:
            e = q.explanation
            assert e is not None
            ids = [t.traj_id for t in q.trajectories]
            assert [len(r) for r in e.rewards] == [min(len(t), MAX_POINTS) for t in q.trajectories]
            r = np.atleast_2d(self.trainer.algo.scores(ids)).mean(0)
            assert list(e.order) == [int(i) for i in np.argsort(-r, kind="stable")]
            if len(ids) == 2:
                p = np.atleast_2d(self.trainer.algo.scores(ids))
                expected = float((1 / (1 + np.exp(-(p[:, 0] - p[:, 1])))).mean())
                assert e.p_first == pytest.approx(expected, rel=1e-6)
            assert explanation_from_json(explanation_to_json(e)) == e
        self.queries.extend(queries)
        super().submit_queries(queries)


@pytest.mark.parametrize(
    ("method", "kind", "clips"),
    [(Method.AILP, FeedbackKind.PREFERENCE, 2), (Method.PEBBLE, FeedbackKind.PREFERENCE, 2),
     (Method.AILP, FeedbackKind.RANKING, 3)],
)  # fmt: skip
def test_every_query_says_why_it_was_asked(tmp_path: Path, method: Method, kind: FeedbackKind, clips: int) -> None:
    cfg = tiny_config(tmp_path)
    cfg = replace(cfg, method=method, feedback=replace(cfg.feedback, kind=kind, clips_per_query=clips))
    tr = build_trainer(cfg, None)
    teacher = Checking()
    teacher.trainer = tr
    tr.feedback = teacher
    tr.train()
    assert teacher.queries
    rules = {q.explanation.selection for q in teacher.queries if q.explanation}
    assert rules <= {"entropy", "uniform"} and "entropy" in rules
    for q in teacher.queries:
        e = q.explanation
        assert e is not None
        if e.selection == "entropy":
            assert e.score is not None and 0 < e.score <= math.comb(clips, 2) * math.log(2) + 1e-9
        assert (e.spread is not None) == (method is Method.PEBBLE)  # an ensemble's members disagree
        if kind is FeedbackKind.RANKING:
            assert e.p_first is None and sorted(e.order) == list(range(clips))
