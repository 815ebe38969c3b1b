"""Tele-operation sessions: the dashboard's "Record a demonstration"."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, status

from backend.service.deps import CallerDep, SessionDep, SettingsDep, get_run_for
from backend.service.errors import ERROR_RESPONSES, responses
from backend.service.run_progress import demonstrations_refused
from backend.service.schemas import TeleopOut
from backend.service.teleop import TeleopSessions, teleop_command

router = APIRouter(tags=["teleop"], responses=ERROR_RESPONSES)


@router.post(
    "/runs/{run_id:int}/teleop",
    status_code=status.HTTP_201_CREATED,
    summary="Start a tele-operation viewer for the run (or get the command that starts one)",
    responses=responses(409, 503),
)
def start_teleop(
    run_id: int, request: Request, session: SessionDep, caller: CallerDep, settings: SettingsDep
) -> TeleopOut:
    run = get_run_for(session, caller, run_id)
    if caller.session_run is not None:
        # Else a session token could mint its successor before it expires, and outlive its TTL.
        raise HTTPException(status.HTTP_403_FORBIDDEN, "a viewer's session token cannot start viewers or mint tokens")
    refused = demonstrations_refused(run)
    if refused:  # an ended run, or a method that would never read what the teacher records
        raise HTTPException(status.HTTP_409_CONFLICT, refused)
    sessions: TeleopSessions = request.app.state.teleop
    public = settings.teleop_public_url or str(request.base_url).rstrip("/")
    if not settings.teleop_local:
        token, expires = sessions.issue(session, caller.user.id, run_id)
        return TeleopOut(url=None, command=teleop_command(public, token, run_id), expires_at=expires,
                         idle_timeout_seconds=None)  # fmt: skip
    # The viewer is a client of this very API process, on loopback.
    api = f"http://127.0.0.1:{request.url.port or settings.port}"
    try:
        viewer = sessions.start(session, caller.user.id, run_id, api)
    except RuntimeError as exc:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, str(exc)) from None
    return TeleopOut(url=viewer.url, command=teleop_command(public, viewer.token, run_id), expires_at=viewer.expires_at,
                     idle_timeout_seconds=sessions.idle_seconds)  # fmt: skip
