"""Gold queries: asked at the run's rate among the learner's own, scored against the true
returns, and kept out of training unless the run says otherwise."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.compose import build_trainer
from backend.learner.feedback import (
    CantTell,
    Choice,
    PreferenceResponse,
    Query,
    RankingResponse,
    RatingResponse,
)
from backend.learner.gold import gold_margin, gold_score, pick_gold
from backend.teachers import SimulatedTeacher, TeacherParams
from tests.conftest import tiny_config


def test_a_gold_query_spans_the_margin_and_is_never_asked_twice() -> None:
    returns = [0.0, 1.0, 2.0, 9.0, 10.0]
    rng = np.random.default_rng(0)
    asked: set[tuple[int, ...]] = set()
    for _ in range(6):  # 2 clear pairs per far end: (0|1|2) x (3|4) gives 6
        ids = pick_gold([10, 11, 12, 13, 14], returns, 2, rng, asked)
        assert ids is not None
        a, b = (returns[i - 10] for i in ids)
        assert abs(a - b) >= gold_margin(returns, 2) == 5.0
        asked.add(tuple(sorted(ids)))
    assert pick_gold([10, 11, 12, 13, 14], returns, 2, rng, asked) is None  # none left
    assert pick_gold([0, 1], [3.0, 3.0], 2, rng, set()) is None  # no margin at all
    assert pick_gold(list(range(5)), returns, 3, rng, set()) is None  # two clusters hold no three
    spread = [0.0, 1.0, 5.0, 9.0, 10.0]  # margin 2.5: one clip from each third
    three = pick_gold(list(range(5)), spread, 3, rng, set())
    assert three is not None and sorted(spread[i] // 4 for i in three) == [0.0, 1.0, 2.0]


def test_gold_scores_each_kind_by_the_true_order() -> None:
    returns = [1.0, 5.0, 3.0]
    assert gold_score(PreferenceResponse(Choice.SECOND), returns[:2]) == 1.0
    assert gold_score(PreferenceResponse(Choice.FIRST), returns[:2]) == 0.0
    assert gold_score(PreferenceResponse(Choice.EQUAL), returns[:2]) == 0.0
    assert gold_score(CantTell(), returns[:2]) is None
    assert gold_score(RankingResponse(((1,), (2,), (0,))), returns) == 1.0
    assert gold_score(RankingResponse(((1,), (0,), (2,))), returns) == pytest.approx(2 / 3)
    assert gold_score(RatingResponse((1, 5, 5)), returns) == pytest.approx(2 / 3)  # the tie misses


class Recording(SimulatedTeacher):
    def __init__(self, params: TeacherParams) -> None:
        super().__init__(params, seed=3)
        self.queries: list[Query] = []

    def submit_queries(self, queries: Any) -> None:
        self.queries.extend(queries)
        super().submit_queries(queries)


@pytest.mark.parametrize("trains", [False, True])
def test_gold_queries_are_asked_at_the_rate_scored_and_trained_on_only_if_asked(tmp_path: Path, trains: bool) -> None:
    cfg = tiny_config(tmp_path)
    cfg = replace(cfg, steps=600, feedback=replace(cfg.feedback, gold_rate=0.25, gold_trains=trains))
    tr = build_trainer(cfg, None)
    teacher = Recording(TeacherParams(epsilon=0.3))  # wrong on about 30 % of strict answers
    tr.feedback = teacher
    tr.train()
    rounds = tr.algo.rounds  # type: ignore[attr-defined]
    gold = [q for q in teacher.queries if q.gold]
    assert len(teacher.queries) == 4 * rounds.rounds_asked and len(gold) == rounds.rounds_asked  # 1 in 4
    margins = [abs(q.trajectories[0].true_return - q.trajectories[1].true_return) for q in gold]
    assert min(margins) > 0
    m = rounds.metrics()
    assert m["feedback/gold_asked"] == len(gold) and m["feedback/gold_answered"] == len(gold)
    assert 0.3 <= m["feedback/gold_accuracy"] < 0.95  # the teacher's mistakes show
    trained = {a.query_id for a in rounds.prefs.answers}
    gold_ids = {q.query_id for q in gold}
    assert (gold_ids <= trained) if trains else not (gold_ids & trained)
    assert len(trained) == len(teacher.queries) - (0 if trains else len(gold))


def test_without_gold_nothing_changes(tmp_path: Path) -> None:
    """gold_rate 0 draws no random number and asks no gold: the run is the run it was before."""
    tr = build_trainer(tiny_config(tmp_path), None)
    teacher = Recording(TeacherParams())
    tr.feedback = teacher
    tr.train()
    assert teacher.queries and not any(q.gold for q in teacher.queries)
    assert "feedback/gold_asked" not in tr.algo.rounds.metrics()  # type: ignore[attr-defined]
