"""Pair readiness with the real renderer: a pair is ready once all its clips are, however they
got there, and the renderer's queue is never filled by work that is done or taken."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlalchemy import select, update

from backend.learner.feedback import Query
from backend.settings import Settings
from backend.worker.db_feedback import DatabaseFeedback
from backend.worker.rendering import ClipRenderer
from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.models import ClipStatus, QueryRecord, QueryStatus, Role, TrajectoryRecord, utcnow
from storage.queue import lease_next
from storage.readiness import settle_queries
from tests import factories as f


def _trajectories(n: int) -> list[Any]:
    out = []
    for i in range(n):
        t = f.point_reach_trajectory(i)
        t.traj_id = i
        out.append(t)
    return out


def _render_all(renderer: ClipRenderer) -> int:
    n = 0
    while renderer.render_one():
        n += 1
    return n


def test_pairs_of_trajectories_rendered_in_an_earlier_round_become_ready(db: Any, tmp_path: Path) -> None:
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run_id = f.run(s, admin).id
        teacher = f.user(s, Role.TEACHER, "t")[0].id
    src = DatabaseFeedback(factory, artifacts, run_id, "point-reach")
    src.recover()
    t = _trajectories(5)
    renderer = ClipRenderer(factory, artifacts, Settings(clip_width=64, clip_height=48))
    try:
        src.submit_queries([Query(0, (t[0], t[1])), Query(1, (t[2], t[3]))])
        assert _render_all(renderer) == 4
        # The next round pairs trajectories that were rendered for the first: nothing is left to
        # render for the first two pairs, and one clip for the third.
        src.submit_queries([Query(2, (t[0], t[2])), Query(3, (t[1], t[3])), Query(4, (t[3], t[4]))])
        with factory() as s:
            ready = {q.learner_qid: q.ready for q in s.scalars(select(QueryRecord))}
        assert ready == {0: True, 1: True, 2: True, 3: True, 4: False}
        assert _render_all(renderer) == 1
    finally:
        renderer.close()
    with transaction(factory) as s:
        assert all(q.ready for q in s.scalars(select(QueryRecord)))
        # Round 2 (later rounds first) is offered to the teacher at once.
        q = lease_next(s, teacher, [run_id], 60)
        assert q is not None and q.learner_qid == 2


def test_the_render_window_skips_pairs_with_nothing_left_to_take(db: Any, tmp_path: Path) -> None:
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run = f.run(s, admin)
        # Sixty high-priority pairs whose clips another renderer is working on right now ...
        busy = [f.query(s, artifacts, run, i, priority=100 + i) for i in range(60)]
        for q in busy:
            q.ready = False
        s.execute(update(TrajectoryRecord).values(clip_status=ClipStatus.RENDERING, clip_claimed_at=utcnow()))
        # ... and a new run's first pair, below them all.
        low = f.query(s, artifacts, run, 99, priority=0)
        low.ready = False
        s.execute(
            update(TrajectoryRecord)
            .where(TrajectoryRecord.id.in_([it.trajectory_id for it in low.items]))
            .values(clip_status=ClipStatus.PENDING)
        )
        low_id = low.id
    renderer = ClipRenderer(factory, artifacts, Settings(clip_width=64, clip_height=48))
    try:
        assert renderer.render_one() and renderer.render_one()
    finally:
        renderer.close()
    with factory() as s:
        q = s.get(QueryRecord, low_id)
        assert q is not None and q.ready


def test_a_pair_with_a_failed_clip_leaves_the_queue(db: Any, tmp_path: Path) -> None:
    _, factory = db
    artifacts = ArtifactStore(tmp_path / "art")
    with transaction(factory) as s:
        admin, _ = f.user(s, Role.ADMIN)
        run = f.run(s, admin)
        broken, fine = f.query(s, artifacts, run, 0), f.query(s, artifacts, run, 1)
        broken.ready = fine.ready = False
        s.execute(update(TrajectoryRecord).values(clip_status=ClipStatus.PENDING))
        artifacts.path(s.get(TrajectoryRecord, broken.items[0].trajectory_id).array_path).write_bytes(b"not a zip")  # type: ignore[union-attr]
        ids = broken.id, fine.id
    renderer = ClipRenderer(factory, artifacts, Settings(clip_width=64, clip_height=48))
    try:
        # The broken clip fails first (it leads its pair); its partner is then never rendered.
        assert _render_all(renderer) == 3
    finally:
        renderer.close()
    with transaction(factory) as s:
        got = {q.id: (q.status, q.ready) for q in s.scalars(select(QueryRecord))}
        assert got == {ids[0]: (QueryStatus.EXPIRED, False), ids[1]: (QueryStatus.PENDING, True)}
        assert settle_queries(s) == (0, 0)  # settled once: nothing moves again
