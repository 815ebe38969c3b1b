"""Clips: H.264 MP4 files, served with HTTP range requests so that browsers can seek."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Query, status
from fastapi.responses import FileResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from backend.service.auth import token_live
from backend.service.deps import (
    ArtifactsDep,
    BoundedId,
    SessionDep,
    SignerDep,
    UnixTimeParam,
    caller_of,
    valid_id,
)
from backend.service.errors import ERROR_RESPONSES
from storage.models import ClipStatus, TrajectoryRecord

router = APIRouter(prefix="/clips", tags=["clips"])
_bearer = HTTPBearer(auto_error=False)


def _authorised(session: Session, rec: TrajectoryRecord, credentials: HTTPAuthorizationCredentials | None) -> bool:
    if credentials is None:
        return False
    found = caller_of(session, credentials.credentials)
    if found is None:
        return False
    allowed = found[1]
    return allowed is None or rec.run_id in allowed


@router.get(
    "/{trajectory_id:int}",
    name="get_clip",
    summary="A trajectory's clip: a signed URL from a query, or a bearer token",
    response_class=FileResponse,
    responses={
        200: {"content": {"video/mp4": {}}},
        206: {"description": "Partial content (range request)", "content": {"video/mp4": {}}},
        416: {"description": "The range is outside the clip"},
        **ERROR_RESPONSES,
    },
)
def get_clip(
    trajectory_id: int,
    session: SessionDep,
    signer: SignerDep,
    artifacts: ArtifactsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    expires: Annotated[
        UnixTimeParam | None,
        Query(description="Expiry of a signed URL (Unix time)"),
    ] = None,
    tok: Annotated[BoundedId | None, Query(description="The token a signed URL was issued to")] = None,
    sig: Annotated[
        str | None, Query(max_length=64, pattern="^[0-9a-f]+$", description="Signature of a signed URL")
    ] = None,
) -> FileResponse:
    rec = session.get(TrajectoryRecord, trajectory_id) if valid_id(trajectory_id) else None
    # A signed URL plays while the token it was issued to lives: revoking it ends the URL too.
    signed = (
        expires is not None
        and tok is not None
        and sig is not None
        and signer.verify(trajectory_id, expires, tok, sig)
        and token_live(session, tok)
    )
    if rec is None or not (signed or _authorised(session, rec, credentials)):
        # One answer for "missing" and "not yours", so ids cannot be probed.
        if credentials is None and not signed:
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a signed clip URL or a bearer token is needed")
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"clip {trajectory_id} not found")
    if rec.clip_status is not ClipStatus.READY or rec.clip_path is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"clip {trajectory_id} is not rendered ({rec.clip_status.value})"
        )
    return FileResponse(
        artifacts.path(rec.clip_path),
        media_type="video/mp4",
        headers={"Cache-Control": "private, max-age=3600"},
    )
