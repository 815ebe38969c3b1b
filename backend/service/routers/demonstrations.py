"""Demonstrations: upload (the documented .npz trajectory format), list, delete."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, File, HTTPException, UploadFile, status
from sqlalchemy import delete, select

from backend.envs import make_env
from backend.learner.trajectory import Trajectory, load_trajectories, save_trajectories
from backend.service.deps import ArtifactsDep, CallerDep, SessionDep, SettingsDep, get_run_for, visible_run_ids
from backend.service.schemas import DemonstrationOut
from storage.models import TERMINAL_STATUSES, DemonstrationRecord

router = APIRouter(tags=["demonstrations"])

UPLOAD_FORMAT = (
    "An .npz as written by `ailp demos` (backend/learner/trajectory.py): `lengths` (N,) int; `obs`, `actions`, "
    "`next_obs`, `rewards`, `successes`, `terminated` with sum(lengths) rows; `qpos`, `qvel` with sum(lengths) + N "
    "rows; optional `context` (N, k) and `meta` (a JSON string). Actions in [-1, 1]."
)


def _out(rec: DemonstrationRecord) -> DemonstrationOut:
    return DemonstrationOut(
        id=rec.id,
        run_id=rec.run_id,
        name=rec.name,
        length=rec.length,
        success=rec.success,
        created_at=rec.created_at,
        used=rec.used_gen is not None,
    )


def _check_shapes(task: str, demos: list[Trajectory]) -> None:
    env = make_env(task, 0)
    try:
        env.reset()
        qpos, qvel = env.physics_state()
        expect = {"obs": env.obs_dim, "next_obs": env.obs_dim, "actions": env.act_dim, "qpos": len(qpos),
                  "qvel": len(qvel)}  # fmt: skip
    finally:
        env.close()
    for i, d in enumerate(demos):
        for name, dim in expect.items():
            arr = getattr(d, name)
            if arr.ndim != 2 or arr.shape[1] != dim:
                raise ValueError(f"file: demonstration {i}: {name} has shape {arr.shape}, expected (T, {dim})")
        if len(d) == 0:
            raise ValueError(f"file: demonstration {i} is empty")
        if not (abs(d.actions) <= 1.0 + 1e-6).all():
            raise ValueError(f"file: demonstration {i}: actions must lie in [-1, 1]")


@router.post(
    "/runs/{run_id}/demonstrations",
    status_code=status.HTTP_201_CREATED,
    summary="Upload demonstrations; the learner takes them at its next LDRE update",
    description=UPLOAD_FORMAT,
)
def upload(
    run_id: int,
    file: Annotated[UploadFile, File(description=UPLOAD_FORMAT)],
    session: SessionDep,
    caller: CallerDep,
    settings: SettingsDep,
    artifacts: ArtifactsDep,
) -> list[DemonstrationOut]:
    run = get_run_for(session, caller, run_id)
    if run.status in TERMINAL_STATUSES:
        raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} is {run.status.value}")
    data = file.file.read(settings.max_upload_bytes + 1)
    if len(data) > settings.max_upload_bytes:
        raise HTTPException(
            status.HTTP_413_CONTENT_TOO_LARGE, f"file: larger than the limit of {settings.max_upload_bytes} bytes"
        )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "upload.npz"
        path.write_bytes(data)
        try:
            demos, _ = load_trajectories(path)
            _check_shapes(run.task, demos)
        except ValueError as exc:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc).replace(str(path), "file")) from None
        except Exception as exc:  # np.load on something that is not an .npz
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                f"file: not a readable .npz trajectory file ({type(exc).__name__})",
            ) from None
    out = []
    for i, d in enumerate(demos):
        rec = DemonstrationRecord(
            run_id=run_id,
            user_id=caller.user.id,
            name=f"{file.filename or 'upload'}#{i}",
            length=len(d),
            true_return=d.true_return,
            success=d.success,
            array_path="",
        )
        session.add(rec)
        session.flush()
        rec.array_path = artifacts.demonstration_key(run_id, rec.id)
        d.task = run.task
        save_trajectories(artifacts.path(rec.array_path), [d], {"task": run.task})
        out.append(_out(rec))
    return out


@router.get("/runs/{run_id}/demonstrations", summary="Demonstrations uploaded to a run")
def list_demos(run_id: int, session: SessionDep, caller: CallerDep) -> list[DemonstrationOut]:
    get_run_for(session, caller, run_id)
    rows = session.scalars(
        select(DemonstrationRecord).where(DemonstrationRecord.run_id == run_id).order_by(DemonstrationRecord.id)
    )
    return [_out(r) for r in rows]


@router.delete(
    "/demonstrations/{demo_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a demonstration the learner has not taken yet",
)
def delete_demo(demo_id: int, session: SessionDep, caller: CallerDep, artifacts: ArtifactsDep) -> None:
    rec = session.get(DemonstrationRecord, demo_id)
    allowed = visible_run_ids(session, caller)
    if rec is None or (allowed is not None and rec.run_id not in allowed):
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"demonstration {demo_id} not found")
    if rec.used_gen is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"demonstration {demo_id} is already in the learner's data")
    path = rec.array_path
    # Conditional, so that a worker taking it at this moment wins cleanly.
    gone = session.execute(
        delete(DemonstrationRecord).where(DemonstrationRecord.id == demo_id, DemonstrationRecord.used_gen.is_(None))
    )
    if gone.rowcount != 1:  # type: ignore[attr-defined]
        raise HTTPException(status.HTTP_409_CONFLICT, f"demonstration {demo_id} is already in the learner's data")
    artifacts.path(path).unlink(missing_ok=True)
