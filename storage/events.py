"""Writing to a run's event stream (read by the server-sent-events endpoint)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import insert
from sqlalchemy.orm import Session

from storage.models import EventRecord

_INSERT = insert(EventRecord.__table__)  # type: ignore[arg-type]


def add_event(session: Session, run_id: int, kind: str, payload: dict[str, Any] | None = None) -> None:
    """Append an event in the session's transaction, written at once: a plain INSERT, as the
    stream is never read back through the session (an ORM object would cost a flush of the
    unit of work on every answer)."""
    session.connection().execute(_INSERT, {"run_id": run_id, "kind": kind, "payload": payload or {}})
