"""What a run learned, as a download: its policy (more formats in "What was taught leaves the
product")."""

from __future__ import annotations

import enum
import shutil
import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, BackgroundTasks, HTTPException, Query, status
from fastapi.responses import FileResponse

from backend.learner.snapshots import PolicyChoice
from backend.service.deps import AdminDep, ArtifactsDep, SessionDep, get_run_for
from backend.service.errors import ERROR_RESPONSES, responses
from backend.service.run_progress import run_config_of

router = APIRouter(prefix="/runs", tags=["runs"])


class ExportFormat(enum.StrEnum):
    POLICY = "policy"
    """The trained actor alone, as TorchScript: ``torch.jit.load(path)(obs)`` gives the action."""


@router.get(
    "/{run_id:int}/export",
    summary="Download what the run learned (admin): its policy as a TorchScript file",
    response_class=FileResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, **ERROR_RESPONSES, **responses(409)},
)
def export_run(
    run_id: int,
    session: SessionDep,
    admin: AdminDep,
    artifacts: ArtifactsDep,
    background: BackgroundTasks,
    format: Annotated[ExportFormat, Query(description="What to export")] = ExportFormat.POLICY,
    which: Annotated[PolicyChoice, Query(description="Which policy: the latest or the best evaluation's")] = (
        PolicyChoice.LATEST
    ),
) -> FileResponse:
    from backend.policy_files import NoPolicyError, export_service_policy

    run = get_run_for(session, admin, run_id)
    cfg = run_config_of(run)
    if cfg is None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} has a config this version cannot read")
    folder = Path(tempfile.mkdtemp(prefix="ailp-export-"))
    out = folder / f"run-{run_id}-{cfg.task}-{which.value}-policy.pt"
    try:
        export_service_policy(cfg, artifacts.run_dir(run_id), run_id, out, which)
    except NoPolicyError as exc:
        shutil.rmtree(folder, ignore_errors=True)
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    # Removed once the response is sent (the file is a few hundred kB; nothing is kept).
    background.add_task(shutil.rmtree, folder, True)
    return FileResponse(out, media_type="application/octet-stream", filename=out.name)
