"""The clip renderer: renders, ahead of the teachers, the trajectories of queried pairs.

It runs in its own process beside the training loop (MuJoCo's GL context and the encoder
would otherwise compete with training for the interpreter), takes trajectories in the order
teachers will see their pairs; ``storage.readiness`` decides when a pair is ready.
"""

from __future__ import annotations

import logging
import os
import time
from datetime import datetime
from typing import Any

from sqlalchemy import ColumnElement, or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from backend.learner.trajectory import load_trajectories
from backend.render.clips import ClipSettings, render_clip
from backend.render.frames import FrameRenderer, make_frame_renderer
from backend.settings import Settings
from storage.artifacts import ArtifactStore
from storage.db import make_engine, make_sessionmaker, transaction
from storage.events import add_event
from storage.models import ClipStatus, QueryItem, QueryRecord, Run, TrajectoryKind, TrajectoryRecord, utcnow
from storage.readiness import CLIP, OPEN_QUERY_STATUSES, RECLAIM_AFTER, has_clip_to_render, settle_queries

log = logging.getLogger("ailp.render")


def clip_settings(settings: Settings) -> ClipSettings:
    return ClipSettings(settings.clip_width, settings.clip_height, settings.clip_stride, settings.clip_fps)


def _todo(t: Any, now: datetime) -> ColumnElement[bool]:
    """A clip nobody is rendering: never taken, or taken by a renderer that went silent."""
    return or_(
        t.clip_status == ClipStatus.PENDING,
        (t.clip_status == ClipStatus.RENDERING) & (t.clip_claimed_at < now - RECLAIM_AFTER),
    )


class ClipRenderer:
    def __init__(self, factory: sessionmaker[Session], artifacts: ArtifactStore, settings: Settings) -> None:
        self.factory = factory
        self.artifacts = artifacts
        self.settings = settings
        self.clip = clip_settings(settings)
        self._renderers: dict[str, FrameRenderer] = {}

    def _claim(self) -> tuple[int, int, str] | None:
        """(trajectory id, run id, task) of the next clip to render, marked as rendering."""
        now = utcnow()
        with transaction(self.factory) as s:
            todo = _todo(TrajectoryRecord, now)
            window = (
                select(QueryRecord.id, QueryRecord.priority)
                .where(
                    QueryRecord.ready.is_(False),
                    QueryRecord.status.in_(OPEN_QUERY_STATUSES),
                    # Queries whose clips are all done or being done elsewhere never fill the window.
                    has_clip_to_render(_todo(CLIP, now)),
                )
                .order_by(QueryRecord.priority.desc(), QueryRecord.id)
                .limit(50)
                .subquery()
            )
            rows = s.execute(
                select(QueryItem.trajectory_id, Run.id, Run.task)
                .join(window, window.c.id == QueryItem.query_id)
                .join(QueryRecord, QueryRecord.id == QueryItem.query_id)
                .join(Run, Run.id == QueryRecord.run_id)
                .order_by(window.c.priority.desc(), window.c.id, QueryItem.position)
            ).all()
            candidates = [(tid, run_id, task) for tid, run_id, task in rows]
            # Then the newest evaluation rollouts (the dashboard's policy clip), after every pair.
            candidates += s.execute(
                select(TrajectoryRecord.id, Run.id, Run.task)
                .join(Run, Run.id == TrajectoryRecord.run_id)
                .where(TrajectoryRecord.kind == TrajectoryKind.EVALUATION, todo)
                .order_by(TrajectoryRecord.id.desc())
                .limit(5)
            ).all()
            for tid, run_id, task in candidates:
                res = s.execute(
                    update(TrajectoryRecord)
                    .where(TrajectoryRecord.id == tid, todo)
                    .values(clip_status=ClipStatus.RENDERING, clip_claimed_at=now)
                    .execution_options(synchronize_session=False)
                )
                if res.rowcount == 1:  # type: ignore[attr-defined]
                    return tid, run_id, task
        return None

    def _renderer(self, task: str) -> FrameRenderer:
        if task not in self._renderers:
            s = self.settings
            self._renderers[task] = make_frame_renderer(task, s.clip_width, s.clip_height, s.clip_quality == "fast")
        return self._renderers[task]

    def render_one(self) -> bool:
        """Render the next clip; False when there is nothing to render."""
        claimed = self._claim()
        if claimed is None:
            return False
        tid, run_id, task = claimed
        key = self.artifacts.clip_key(run_id, tid)
        try:
            with self.factory() as s:
                rec = s.get(TrajectoryRecord, tid)
                assert rec is not None
                path = rec.array_path
            traj = load_trajectories(self.artifacts.path(path))[0][0]
            t0 = time.perf_counter()
            frames = render_clip(self._renderer(task), traj, self.artifacts.path(key), self.clip)
            seconds = time.perf_counter() - t0
        except Exception as exc:  # a broken trajectory must not stop the renderer
            log.exception("clip %s failed", tid)
            with transaction(self.factory) as s:
                s.execute(
                    update(TrajectoryRecord)
                    .where(TrajectoryRecord.id == tid)
                    .values(clip_status=ClipStatus.FAILED, clip_error=str(exc)[:2000])
                )
                settle_queries(s, trajectory_ids=[tid])
            return True
        with transaction(self.factory) as s:
            s.execute(
                update(TrajectoryRecord)
                .where(TrajectoryRecord.id == tid)
                .values(clip_status=ClipStatus.READY, clip_path=key, clip_error=None)
            )
            settle_queries(s, trajectory_ids=[tid])
            add_event(s, run_id, "clip", {"trajectory_id": tid, "frames": frames, "seconds": round(seconds, 3)})
        return True

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


def render_forever(settings_data: dict[str, Any], parent_pid: int) -> None:
    """Entry point of the renderer process; exits when its parent (the worker) is gone."""
    from backend.render.gl import choose_gl_backend

    logging.basicConfig(level=logging.INFO, format="%(asctime)s render %(message)s")
    settings = Settings(**settings_data)
    backend = choose_gl_backend(settings.mujoco_gl)
    log.info("rendering with MUJOCO_GL=%s", backend)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    engine = make_engine(settings.database_url)
    renderer = ClipRenderer(make_sessionmaker(engine), ArtifactStore(settings.artifact_dir), settings)
    try:
        while os.getppid() == parent_pid:
            if not renderer.render_one():
                time.sleep(0.2)
    finally:
        renderer.close()
        engine.dispose()
