from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from backend.service.deps import SessionDep

router = APIRouter(tags=["health"])


@router.get("/health", summary="Liveness and database check (no token needed)")
def health(session: SessionDep) -> dict[str, str]:
    session.execute(text("SELECT 1"))
    return {"status": "ok"}
