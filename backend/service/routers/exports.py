"""What a run was taught and what it learned, as downloads (admin only): its teaching dataset in
the field's formats (``backend/teaching_data``), streamed as a zip of the export's folder, or
its policy as a TorchScript file."""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, BackgroundTasks, HTTPException, Query, status
from fastapi.responses import FileResponse, StreamingResponse

from backend.learner.config import ConfigError
from backend.learner.snapshots import PolicyChoice
from backend.service.deps import AdminDep, ArtifactsDep, SessionDep, SettingsDep, SignerDep, get_run_for
from backend.service.errors import ERROR_RESPONSES, responses
from backend.service.run_progress import run_config_of
from backend.teaching_data.formats import ExportFormat

router = APIRouter(prefix="/runs", tags=["runs"])

_CHUNK = 1 << 20


class _Pipe:
    """A write-only, unseekable file: what ``zipfile`` writes is handed on in pieces (zipfile
    then writes sizes after each member, so nothing needs to be held to seek back)."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.written = 0

    def write(self, b: bytes) -> int:
        self.parts.append(bytes(b))
        self.written += len(b)
        return len(b)

    def tell(self) -> int:
        return self.written

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out, self.parts = b"".join(self.parts), []
        return out


def _zip_stream(folder: Path, prefix: str) -> Iterator[bytes]:
    """The folder as a zip, file by file in 1 MiB pieces; the folder is removed at the end (or
    when the client goes away)."""
    pipe = _Pipe()
    try:
        with zipfile.ZipFile(pipe, "w", compression=zipfile.ZIP_STORED) as z:  # type: ignore[call-overload]
            for path in sorted(p for p in folder.rglob("*") if p.is_file()):
                with (
                    path.open("rb") as src,
                    z.open(f"{prefix}/{path.relative_to(folder)}", "w", force_zip64=True) as dst,
                ):
                    while chunk := src.read(_CHUNK):
                        dst.write(chunk)
                        yield pipe.take()
                yield pipe.take()
        yield pipe.take()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@router.get(
    "/{run_id:int}/export",
    summary="Download what the run was taught (its dataset: hf, minari, lerobot; a zip) or learned (its policy)",
    response_class=FileResponse,
    response_model=None,
    responses={
        200: {"content": {"application/octet-stream": {}, "application/zip": {}}},
        **ERROR_RESPONSES,
        **responses(409),
    },
)
def export_run(
    run_id: int,
    session: SessionDep,
    admin: AdminDep,
    artifacts: ArtifactsDep,
    settings: SettingsDep,
    signer: SignerDep,
    background: BackgroundTasks,
    format: Annotated[ExportFormat, Query(description="What to export")] = ExportFormat.POLICY,
    which: Annotated[PolicyChoice, Query(description="Which policy: the latest or the best evaluation's")] = (
        PolicyChoice.LATEST
    ),
) -> FileResponse | StreamingResponse:
    from backend.policy_files import NoPolicyError, export_service_policy

    run = get_run_for(session, admin, run_id)
    cfg = run_config_of(run)
    if cfg is None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} has a config this version cannot read")
    folder = Path(tempfile.mkdtemp(prefix="ailp-export-"))
    if format.is_dataset:
        return _export_dataset(session, run_id, f"run-{run_id}-{cfg.task}-{format.value}", format, folder,
                               artifacts, settings, signer)  # fmt: skip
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


def _export_dataset(
    session: SessionDep,
    run_id: int,
    name: str,
    fmt: ExportFormat,
    folder: Path,
    artifacts: ArtifactsDep,
    settings: SettingsDep,
    signer: SignerDep,
) -> StreamingResponse:
    from backend.teaching_data.formats import write_dataset
    from backend.teaching_data.service_run import read_service_run

    try:
        data = read_service_run(session, run_id, artifacts, signer.pseudonym, str(settings.data_dir))
        write_dataset(data, fmt, folder)
    except ConfigError as exc:
        shutil.rmtree(folder, ignore_errors=True)
        raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} cannot be exported: {exc}") from None
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return StreamingResponse(_zip_stream(folder, name), media_type="application/zip",
                             headers={"Content-Disposition": f'attachment; filename="{name}.zip"'})  # fmt: skip
