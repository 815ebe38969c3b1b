"""Teaching datasets uploaded to the service (hf exports, zipped), for new runs to start from
(``RunCreate.init_from_dataset``); a run's own dataset is ``GET /api/runs/{id}/export``."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, File, HTTPException, UploadFile, status
from pydantic import BaseModel

from backend.service.deps import AdminDep, ArtifactsDep, SettingsDep
from backend.service.errors import ERROR_RESPONSES, responses, unprocessable
from backend.teaching_data.hf import DatasetError
from backend.teaching_data.upload import store_upload

router = APIRouter(prefix="/datasets", tags=["datasets"], responses=ERROR_RESPONSES)

_FORMAT = ("A zip of an hf export (`ailp export --format hf`, or the zip `GET /api/runs/{id}/export?format=hf` "
           "sends): its dataset.json at the top or in one folder, and its three tables")  # fmt: skip


class DatasetOut(BaseModel):
    dataset_id: str
    """What ``init_from_dataset`` of a new run names."""
    task: str
    name: str
    counts: dict[str, Any]
    """Episodes (by source), steps, answered queries (by kind)."""


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    summary="Upload a teaching dataset (admin): checked whole, it is then what new runs may start from",
    description=_FORMAT,
    responses=responses(413),
)
def upload_dataset(
    file: Annotated[UploadFile, File(description=_FORMAT)],
    admin: AdminDep,
    settings: SettingsDep,
    artifacts: ArtifactsDep,
) -> DatasetOut:
    limit = settings.max_dataset_upload_bytes
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "upload.zip"
        size = 0
        with path.open("wb") as out:
            while chunk := file.file.read(1 << 20):
                size += len(chunk)
                if size > limit:
                    raise HTTPException(
                        status.HTTP_413_CONTENT_TOO_LARGE, f"file: larger than the limit of {limit} bytes"
                    )
                out.write(chunk)
        try:
            dataset_id, card = store_upload(path, artifacts.datasets_dir(), limit)
        except DatasetError as exc:
            raise unprocessable(("body", "file"), str(exc).removeprefix("file: ")) from None
    return DatasetOut(dataset_id=dataset_id, task=card["task"], name=str(card.get("name", "")), counts=card["counts"])
