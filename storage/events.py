"""Writing to a run's event stream (read by the server-sent-events endpoint)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from storage.models import EventRecord


def add_event(session: Session, run_id: int, kind: str, payload: dict[str, Any] | None = None) -> None:
    session.add(EventRecord(run_id=run_id, kind=kind, payload=payload or {}))
