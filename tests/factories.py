"""Rows for storage, worker and API tests: real trajectories (point-reach rollouts), real files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from sqlalchemy.orm import Session

from backend.envs import make_env
from backend.learner.rollout import rollout
from backend.learner.trajectory import Trajectory, save_trajectories
from backend.service.auth import create_user
from storage.artifacts import ArtifactStore
from storage.models import ClipStatus, QueryItem, QueryRecord, Role, Run, RunAccess, TrajectoryRecord, User


def point_reach_trajectory(seed: int) -> Trajectory:
    env = make_env("point-reach", seed)
    rng = np.random.default_rng(seed)
    return rollout(env, lambda o: rng.uniform(-1, 1, 2))


def user(session: Session, role: Role, name: str = "u") -> tuple[User, str]:
    u, token = create_user(session, name, role)
    session.flush()
    return u, token


def run(session: Session, owner: User, task: str = "point-reach") -> Run:
    r = Run(name="r", task=task, method="ailp", config={"task": task, "steps": 1000}, owner_id=owner.id)
    session.add(r)
    session.flush()
    return r


def invite(session: Session, u: User, r: Run) -> None:
    session.add(RunAccess(user_id=u.id, run_id=r.id))
    session.flush()


def trajectory(
    session: Session, artifacts: ArtifactStore, r: Run, seed: int, clip: Path | None = None
) -> TrajectoryRecord:
    traj = point_reach_trajectory(seed)
    rec = TrajectoryRecord(
        run_id=r.id, length=len(traj), true_return=traj.true_return, success=traj.success, array_path=""
    )
    session.add(rec)
    session.flush()
    rec.array_path = artifacts.trajectory_key(r.id, rec.id)
    save_trajectories(artifacts.path(rec.array_path), [traj], {"task": "point-reach"})
    if clip is not None:
        rec.clip_path = artifacts.clip_key(r.id, rec.id)
        dst = artifacts.path(rec.clip_path)
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_bytes(clip.read_bytes())
        rec.clip_status = ClipStatus.READY
    return rec


def query(
    session: Session,
    artifacts: ArtifactStore,
    r: Run,
    seed: int,
    priority: int = 0,
    clip: Path | None = None,
    clips: int = 2,
    kind: str = "preference",
) -> QueryRecord:
    trajs = [trajectory(session, artifacts, r, clips * seed + k, clip) for k in range(clips)]
    q = QueryRecord(
        run_id=r.id,
        kind=kind,
        items=[QueryItem(position=k, trajectory_id=t.id) for k, t in enumerate(trajs)],
        learner_qid=seed,
        priority=priority,
        ready=True,
    )
    session.add(q)
    session.flush()
    return q


FIRST: dict[str, str] = {"kind": "preference", "choice": "first"}
"""The stored (and API) form of "the first (left) clip is better"."""
SECOND: dict[str, str] = {"kind": "preference", "choice": "second"}
EQUAL: dict[str, str] = {"kind": "preference", "choice": "equal"}
CANT_TELL: dict[str, str] = {"kind": "cant_tell"}
RESPONSES = {"left": FIRST, "right": SECOND, "equal": EQUAL, "skip": CANT_TELL}
"""The label page's four answers to a pair."""
