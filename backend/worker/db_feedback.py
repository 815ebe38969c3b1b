"""The learner's feedback source and metrics sink, backed by the service's database.

Queries the learner proposes become rows (their trajectories saved to the artifact store, their
clips queued for rendering); labels and demonstrations that teachers gave through the API flow
back at the learner's next LDRE update. Generations (see ``storage.models``) make this
crash-safe: ``state_dict`` is taken at each checkpoint and numbers it; ``recover`` hands back to
a restored learner everything used or asked after the checkpoint it was restored from.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from datetime import timedelta
from typing import Any

import torch
from sqlalchemy import ColumnElement, and_, delete, exists, select, true, update
from sqlalchemy.orm import Session, sessionmaker

from backend.learner.demo_buffer import DemoBuffer
from backend.learner.explanation import explanation_to_json
from backend.learner.feedback import Answer, Query, response_from_json
from backend.learner.gold import fails_gate, gold_score
from backend.learner.trajectory import Trajectory, load_trajectories, save_trajectories
from backend.learner.trajectory_check import TaskShape, check_file, shape_of_task
from storage.artifacts import ArtifactStore
from storage.db import transaction
from storage.events import add_event
from storage.feedback import untaken, untaken_demonstrations
from storage.models import (
    ClipStatus,
    DemonstrationRecord,
    LabelRecord,
    MetricRecord,
    QueryItem,
    QueryRecord,
    Run,
    TrajectoryKind,
    TrajectoryRecord,
    utcnow,
)
from storage.readiness import query_clip_ids, settle_queries
from storage.run_states import ACTIVE_STATUSES
from storage.runs import LostClaim
from storage.teachers import answered_queries, hold_teachers

ROUND_PRIORITY = 10_000
"""Priority = round * ROUND_PRIORITY - rank: later rounds first, the selector's order within."""


class DatabaseFeedback:
    def __init__(
        self,
        factory: sessionmaker[Session],
        artifacts: ArtifactStore,
        run_id: int,
        task: str,
        undo_window: float = 0.0,
        max_array_bytes: int = 64 * 1024 * 1024,
        epoch: int | None = None,
        gate: tuple[int, float] = (0, 0.0),
    ) -> None:
        self.factory = factory
        self.gate = gate
        """The gold gate: (gold answers after which a teacher is checked, the accuracy they must
        keep); (0, _) is none."""
        self.epoch = epoch
        """The claim this learner holds the run by: labels and demonstrations are taken only
        while the run is still held at it (a worker thawed after a takeover takes nothing)."""
        self.task = task
        self.task_shape: TaskShape | None = None
        self.max_array_bytes = max_array_bytes
        """Demonstration files beyond this size (decompressed) are quarantined unread."""
        self.undo_window = undo_window
        """Seconds a label waits before the learner takes it (the teacher may still undo it)."""
        self.artifacts = artifacts
        self.run_id = run_id
        self.gen = 0
        """Generation of the work being done now (since the last checkpoint)."""
        self.restored_gen = -1
        """Generation of the checkpoint the learner was restored from (-1: a fresh start)."""
        self.on_queries: Callable[[], None] | None = None
        """Called once new pairs are written (their clips are to be rendered now)."""
        self.round = 0
        self.traj_rows: dict[int, int] = {}
        """Learner trajectory-store id -> trajectories row, for trajectories already saved."""

    # ----- FeedbackSource ---------------------------------------------------------------
    def submit_queries(self, queries: Sequence[Query]) -> None:
        if not queries:
            return
        with transaction(self.factory) as s:
            if not s.scalar(select(self._still_held())):
                # Pairs of a learner state that another worker has replaced would reach teachers
                # under ids the new state uses for its own.
                raise LostClaim(f"run {self.run_id} is no longer held at epoch {self.epoch}")
            for rank, q in enumerate(queries):
                rows = [self._trajectory_row(s, traj) for traj in q.trajectories]
                s.add(
                    QueryRecord(
                        run_id=self.run_id,
                        kind=q.kind.value,
                        items=[QueryItem(position=i, trajectory_id=row) for i, row in enumerate(rows)],
                        learner_qid=q.query_id,
                        gen=self.gen,
                        round=self.round,
                        priority=self.round * ROUND_PRIORITY - rank,
                        gold=q.gold,
                        explanation=None if q.explanation is None else explanation_to_json(q.explanation),
                    )
                )
            s.flush()
            # A query of trajectories rendered for an earlier round is ready now.
            settle_queries(s, run_id=self.run_id)
            add_event(s, self.run_id, "queries", {"round": self.round, "count": len(queries)})
        self.round += 1
        if self.on_queries is not None:
            self.on_queries()

    def _trajectory_row(self, s: Session, traj: Trajectory) -> int:
        if traj.traj_id in self.traj_rows:
            return self.traj_rows[traj.traj_id]
        rec = TrajectoryRecord(
            run_id=self.run_id,
            length=len(traj),
            true_return=traj.true_return,
            success=traj.success,
            array_path="",
            clip_status=ClipStatus.PENDING,
        )
        s.add(rec)
        s.flush()
        key = self.artifacts.trajectory_key(self.run_id, rec.id)
        save_trajectories(self.artifacts.path(key), [traj], {"task": traj.task})
        rec.array_path = key
        self.traj_rows[traj.traj_id] = rec.id
        return rec.id

    def record_evaluation(self, traj: Trajectory, env_steps: int) -> None:
        """Keep one evaluation rollout, to be rendered for the dashboard."""
        with transaction(self.factory) as s:
            rec = TrajectoryRecord(
                run_id=self.run_id,
                kind=TrajectoryKind.EVALUATION,
                length=len(traj),
                true_return=traj.true_return,
                success=traj.success,
                env_steps=env_steps,
                array_path="",
                clip_status=ClipStatus.PENDING,
            )
            s.add(rec)
            s.flush()
            rec.array_path = self.artifacts.trajectory_key(self.run_id, rec.id)
            save_trajectories(self.artifacts.path(rec.array_path), [traj], {"task": traj.task})

    def _apply_gate(self, s: Session, ready: ColumnElement[bool]) -> None:
        """Hold back the teachers whose gold accuracy fails the gate, before their labels are
        taken: the hold is a row, so ``untaken`` (and a run's completion) respect it at once.
        Only the teachers with labels ready to take are checked, so a learner's frequent look
        for labels (every LDRE update) reads nothing more while none arrive."""
        waiting = list(s.scalars(select(LabelRecord.user_id).where(ready).distinct()))
        if not waiting:
            return
        after, accuracy = self.gate
        failing = []
        for user_id, answers in answered_queries(s, self.run_id, gold=True, user_ids=waiting).items():
            scores = [g for a in answers if (g := gold_score(response_from_json(a.response), a.returns)) is not None]
            if fails_gate(scores, after, accuracy):
                failing.append(user_id)
        for user_id in hold_teachers(s, self.run_id, failing):
            add_event(s, self.run_id, "teacher_held", {"user_id": user_id})

    def collect_answers(self) -> list[Answer]:
        with transaction(self.factory) as s:
            ready = and_(
                untaken(self.run_id),
                LabelRecord.created_at <= utcnow() - timedelta(seconds=self.undo_window),
                self._still_held(),
            )
            if self.gate[0] > 0:
                self._apply_gate(s, ready)
            rows = s.execute(
                update(LabelRecord)
                .where(ready)
                .values(used_gen=self.gen)
                .returning(LabelRecord.id, LabelRecord.query_id, LabelRecord.response)
            ).all()
            if not rows:
                return []
            queries = {q.id: q for q in s.scalars(select(QueryRecord).where(QueryRecord.id.in_([r[1] for r in rows])))}
            answers = []
            for _, query_id, response in sorted(rows, key=lambda r: r[0]):
                q = queries[query_id]
                # The API checked the response against its query before storing it.
                value = response_from_json(response)
                if q.learner_qid is not None:
                    answers.append(Answer(q.learner_qid, value, gold=q.gold))
                else:
                    trajs = tuple(self._load_trajectory(s, tid) for tid in query_clip_ids(q))
                    answers.append(Answer(-1, value, trajs, gold=q.gold))
        return answers

    def _load_trajectory(self, s: Session, row_id: int) -> Trajectory:
        rec = s.get(TrajectoryRecord, row_id)
        assert rec is not None
        traj = load_trajectories(self.artifacts.path(rec.array_path))[0][0]
        return traj

    def collect_demonstrations(self) -> list[Trajectory]:
        """New demonstrations. One that cannot be used (the API checked it at upload; this is
        the second line of defence) is quarantined with its reason, and the run goes on."""
        with transaction(self.factory) as s:
            rows = s.execute(
                update(DemonstrationRecord)
                .where(untaken_demonstrations(self.run_id), self._still_held())
                .values(used_gen=self.gen)
                .returning(DemonstrationRecord.id, DemonstrationRecord.array_path)
            ).all()
        demos: list[Trajectory] = []
        for demo_id, path in sorted(rows):
            try:
                file = self.artifacts.path(path)
                trajs = check_file(file, self._shape(), self.max_array_bytes)
                # Added as the learner will add them: what fails here is quarantined, never fatal.
                DemoBuffer(torch.device("cpu")).add(trajs)
                demos.extend(trajs)
            except Exception as exc:
                self._reject(demo_id, str(exc) if isinstance(exc, ValueError) else type(exc).__name__)
        return demos

    def _still_held(self) -> ColumnElement[bool]:
        if self.epoch is None:  # not a service worker's (tests, tools)
            return true()
        return exists().where(Run.id == self.run_id, Run.epoch == self.epoch, Run.status.in_(ACTIVE_STATUSES))

    def _shape(self) -> TaskShape:
        if self.task_shape is None:
            self.task_shape = shape_of_task(self.task)
        return self.task_shape

    def _reject(self, demo_id: int, reason: str) -> None:
        reason = reason.replace(str(self.artifacts.root), "")[:300]
        with transaction(self.factory) as s:
            s.execute(
                update(DemonstrationRecord)
                .where(DemonstrationRecord.id == demo_id)
                .values(used_gen=None, rejected_at=utcnow(), rejected_reason=reason)
            )
            add_event(s, self.run_id, "demonstration_rejected", {"id": demo_id, "reason": reason})

    def state_dict(self) -> dict[str, Any]:
        """Taken at each checkpoint: the checkpoint holds everything used up to ``gen``."""
        state = {"gen": self.gen, "round": self.round, "traj_rows": dict(self.traj_rows)}
        self.gen += 1
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.restored_gen = int(state["gen"])
        self.gen = self.restored_gen + 1
        self.round = int(state["round"])
        self.traj_rows = {int(k): int(v) for k, v in state["traj_rows"].items()}

    # ----- crash recovery ---------------------------------------------------------------
    def recover(self) -> dict[str, int]:
        """Return to the queue what the restored learner state does not contain."""
        g = self.restored_gen
        with transaction(self.factory) as s:
            labels = s.execute(
                update(LabelRecord)
                .where(LabelRecord.run_id == self.run_id, LabelRecord.used_gen > g)
                .values(used_gen=None)
                .execution_options(synchronize_session=False)
            ).rowcount  # type: ignore[attr-defined]
            demos = s.execute(
                update(DemonstrationRecord)
                .where(DemonstrationRecord.run_id == self.run_id, DemonstrationRecord.used_gen > g)
                .values(used_gen=None)
                .execution_options(synchronize_session=False)
            ).rowcount  # type: ignore[attr-defined]
            # Pairs asked by the lost state stay in the queue; their answers will carry the
            # trajectories (the learner adopts them).
            queries = s.execute(
                update(QueryRecord)
                .where(QueryRecord.run_id == self.run_id, QueryRecord.gen > g, QueryRecord.learner_qid.is_not(None))
                .values(learner_qid=None)
                .execution_options(synchronize_session=False)
            ).rowcount  # type: ignore[attr-defined]
            if self.round == 0 and g < 0:
                existing = s.scalar(
                    select(QueryRecord.round)
                    .where(QueryRecord.run_id == self.run_id)
                    .order_by(QueryRecord.round.desc())
                    .limit(1)
                )
                self.round = 0 if existing is None else existing + 1
            out = {"labels": int(labels), "demonstrations": int(demos), "queries": int(queries)}
            add_event(s, self.run_id, "recovered", {"restored_gen": g, **out})
        return out


class DatabaseMetrics:
    """Metrics records as rows (one per scalar), for the API's time series."""

    def __init__(self, factory: sessionmaker[Session], run_id: int) -> None:
        self.factory = factory
        self.run_id = run_id

    def write(self, record: dict[str, Any]) -> None:
        step, env_steps = int(record.get("step", 0)), int(record.get("env_steps", 0))
        rows = [
            MetricRecord(run_id=self.run_id, name=k, env_steps=env_steps, step=step, value=float(v))
            for k, v in record.items()
            if "/" in k and isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        ]
        if not rows:
            return
        with transaction(self.factory) as s:
            s.add_all(rows)
            if any(r.name.startswith("eval/") for r in rows):
                payload = {r.name: r.value for r in rows}
                add_event(s, self.run_id, "evaluation", {"step": step, "env_steps": env_steps, **payload})

    def truncate_after(self, env_steps: int) -> None:
        with transaction(self.factory) as s:
            s.execute(
                delete(MetricRecord).where(MetricRecord.run_id == self.run_id, MetricRecord.env_steps > env_steps)
            )
