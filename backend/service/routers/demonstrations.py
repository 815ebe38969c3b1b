"""Demonstrations: upload (the documented .npz trajectory format), list, delete."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, File, HTTPException, UploadFile, status
from sqlalchemy import select

from backend.learner.trajectory import save_trajectories
from backend.learner.trajectory_check import check_file, shape_of_task
from backend.service.deps import (
    ArtifactsDep,
    Caller,
    CallerDep,
    SessionDep,
    SettingsDep,
    get_run_for,
    valid_id,
    visible_run_ids,
)
from backend.service.errors import ERROR_RESPONSES, responses, unprocessable
from backend.service.run_progress import demonstrations_refused
from backend.service.schemas import DemonstrationOut
from storage.feedback import delete_untaken_demonstration
from storage.models import DemonstrationRecord, Run
from storage.queue import RunEnded, lock_open_run

router = APIRouter(tags=["demonstrations"], responses=ERROR_RESPONSES)

UPLOAD_FORMAT = (
    "An .npz as written by `ailp demos` (backend/learner/trajectory.py): `lengths` (N,) int; `obs`, `actions`, "
    "`next_obs`, `rewards`, `successes`, `terminated` with sum(lengths) rows; `qpos`, `qvel` with sum(lengths) + N "
    "rows; optional `context` (N, k) and `meta` (a JSON string). Numbers only, all finite; every length > 0; "
    "actions in [-1, 1]; dimensions those of the run's task."
)


def _display_name(filename: str | None) -> str:
    """The uploaded file's name without control characters or folders, for listings."""
    name = "".join(c for c in (filename or "") if c.isprintable()).rsplit("/", 1)[-1].strip()
    return name[:180] or "upload"


def _out(rec: DemonstrationRecord, caller: Caller) -> DemonstrationOut:
    mine = caller.is_admin or rec.user_id == caller.user.id
    return DemonstrationOut(
        id=rec.id,
        run_id=rec.run_id,
        name=rec.name,
        length=rec.length,
        success=rec.success,
        created_at=rec.created_at,
        used=rec.used_gen is not None,
        rejected=rec.rejected_at is not None,
        rejected_reason=rec.rejected_reason if mine else None,
        uploaded_by=rec.user_id,
    )


@router.post(
    "/runs/{run_id:int}/demonstrations",
    status_code=status.HTTP_201_CREATED,
    summary="Upload demonstrations; the learner takes them at its next LDRE update",
    description=UPLOAD_FORMAT,
    responses=responses(409, 413),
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
    refused = demonstrations_refused(run)
    if refused:
        raise HTTPException(status.HTTP_409_CONFLICT, refused)
    data = file.file.read(settings.max_upload_bytes + 1)
    if len(data) > settings.max_upload_bytes:
        raise HTTPException(
            status.HTTP_413_CONTENT_TOO_LARGE, f"file: larger than the limit of {settings.max_upload_bytes} bytes"
        )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "upload.npz"
        path.write_bytes(data)
        try:
            demos = check_file(path, shape_of_task(run.task), settings.max_upload_array_bytes)
        except ValueError as exc:  # TrajectoryFileError: "<array or file>: <problem>"
            array, _, problem = str(exc).replace(str(path), "file").partition(": ")
            loc = ("body", "file") if array == "file" else ("body", "file", array)
            raise unprocessable(loc, problem or array) from None
    try:
        # It may have ended, or a worker may have started it, while the file was checked; the
        # row lock orders this write against the worker's claim (behaviour cloning reads
        # uploads only at its first step).
        lock_open_run(session, run_id)
    except RunEnded as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    locked = session.get(Run, run_id, populate_existing=True)  # as locked: nothing changes it now
    assert locked is not None
    refused = demonstrations_refused(locked)
    if refused:
        raise HTTPException(status.HTTP_409_CONFLICT, refused)
    out = []
    for i, d in enumerate(demos):
        rec = DemonstrationRecord(
            run_id=run_id,
            user_id=caller.user.id,
            name=_display_name(file.filename) + f"#{i}",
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
        out.append(_out(rec, caller))
    return out


@router.get("/runs/{run_id:int}/demonstrations", summary="Demonstrations uploaded to a run")
def list_demos(run_id: int, session: SessionDep, caller: CallerDep) -> list[DemonstrationOut]:
    get_run_for(session, caller, run_id)
    rows = session.scalars(
        select(DemonstrationRecord).where(DemonstrationRecord.run_id == run_id).order_by(DemonstrationRecord.id)
    )
    return [_out(r, caller) for r in rows]


@router.delete(
    "/demonstrations/{demo_id:int}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a demonstration the learner has not taken yet (teachers: only their own uploads)",
    responses=responses(409),
)
def delete_demo(demo_id: int, session: SessionDep, caller: CallerDep, artifacts: ArtifactsDep) -> None:
    rec = session.get(DemonstrationRecord, demo_id) if valid_id(demo_id) else None
    allowed = visible_run_ids(session, caller)
    if rec is None or (allowed is not None and rec.run_id not in allowed):
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"demonstration {demo_id} not found")
    if not caller.is_admin and rec.user_id != caller.user.id:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "teachers may delete only the demonstrations they uploaded")
    if rec.used_gen is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"demonstration {demo_id} is already in the learner's data")
    path = rec.array_path
    if not delete_untaken_demonstration(session, demo_id):
        raise HTTPException(status.HTTP_409_CONFLICT, f"demonstration {demo_id} is already in the learner's data")
    artifacts.path(path).unlink(missing_ok=True)
