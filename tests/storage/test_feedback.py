from __future__ import annotations

from typing import Any

from sqlalchemy import func, select, update

from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.feedback import feedback_tally, standing, untaken, unused_feedback
from storage.models import LabelRecord, QueryStatus, Role
from storage.queue import answer, lease_next, undo_last
from storage.teachers import teacher_stats
from tests import factories as f


def test_standing_and_untaken_labels_and_the_tally(db: Any, tmp_path: Any) -> None:
    """Two teachers answer; one takes an answer back; the learner takes one: every count here
    follows from the one rule of which labels stand."""
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN, "admin")
        t1, _ = f.user(s, Role.TEACHER, "t1")
        t2, _ = f.user(s, Role.TEACHER, "t2")
        run = f.run(s, admin)
        for i in range(3):
            f.query(s, artifacts, run, i, priority=i)
        ids = (run.id, t1.id, t2.id)
    run_id, u1, u2 = ids
    for user, response in ((u1, f.FIRST), (u2, f.CANT_TELL), (u1, f.EQUAL)):
        with transaction(factory) as s:
            q = lease_next(s, user, [run_id], 60)
            assert q is not None
            answer(s, q, user, response, 1, 1000)
    with transaction(factory) as s:
        undo_last(s, u1, [run_id], 60)  # the EQUAL
        first = next(lab for lab in s.scalars(select(LabelRecord)) if lab.response == f.FIRST)
        s.execute(update(LabelRecord).where(LabelRecord.id == first.id).values(used_gen=0))
    with factory() as s:
        assert s.scalar(select(func.count()).where(standing(run_id))) == 2
        assert s.scalar(select(func.count()).where(standing(run_id, u1))) == 1
        assert s.scalar(select(func.count()).where(untaken(run_id))) == 1  # the can't-tell
        assert unused_feedback(s, run_id) == 1
        t = feedback_tally(s, run_id)
        assert t.responses == {("cant_tell", None): 1, ("preference", "first"): 1} and t.labels_used == 1
        assert t.queries.get(QueryStatus.ANSWERED) == 2 and t.queries.get(QueryStatus.LEASED) == 1
        stats = teacher_stats(s, run_id)
        assert (stats[u1].labels, stats[u1].skip_rate) == (1, 0.0) and (stats[u2].labels, stats[u2].skip_rate) == (
            1,
            1.0,
        )
