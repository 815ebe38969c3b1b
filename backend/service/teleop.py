"""Tele-operation sessions the service starts for the dashboard's "Record a demonstration":
one ``ailp teleop`` process per (run, teacher), bound to 127.0.0.1 on a free port, with a
session token for that run only. When the viewer stops (idle timeout, or the service shutting
down) its token is revoked, so it stops working with it."""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.service.auth import hash_token, issue_token, revoke_token
from storage.db import transaction
from storage.models import Token, User, utcnow
from teacher_ui.cli import TOKEN_ENV

log = logging.getLogger(__name__)

READY_TIMEOUT = 60.0
"""Seconds to wait for a started viewer to accept connections (it loads the task's meshes)."""
REVOKE_ATTEMPTS = 6
"""Tries to revoke a stopped viewer's token, backing off (90 s in all), each failure logged."""
_pause = time.sleep


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def teleop_command(api: str, token: str, run_id: int) -> str:
    """What a teacher runs on their own machine: the token in the environment, where other users'
    ``ps`` does not show it."""
    return f"{TOKEN_ENV}={token} ailp teleop --api {api} --run {run_id}"


@dataclass
class TeleopSession:
    run_id: int
    user_id: int
    port: int
    token: str
    """Kept in this process only, to show its owner the command again."""
    token_hash: str
    expires_at: datetime | None
    process: subprocess.Popen[bytes]
    errors: Any
    """The viewer's stderr (a temporary file)."""

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def alive(self) -> bool:
        return self.process.poll() is None


class TeleopSessions:
    """The live viewers of one API process."""

    def __init__(self, factory: Any, idle_seconds: float, token_seconds: float, evict: Any) -> None:
        # ``factory``: a sessionmaker, for the revocation when a viewer stops (another thread).
        self.factory = factory
        self.idle_seconds = idle_seconds
        self.token_seconds = token_seconds
        self.evict = evict
        """Forgets a token hash in the API's caller cache (a revoked token is refused at once)."""
        self._lock = threading.Lock()
        self._sessions: dict[tuple[int, int], TeleopSession] = {}

    def issue(self, session: Session, user_id: int, run_id: int) -> tuple[str, datetime | None]:
        """A session token for the run, committed (the viewer uses it at once); also what the
        ``ailp teleop`` command shows."""
        user = session.get(User, user_id)
        assert user is not None
        # One live session token per teacher and run: a new one replaces the last (200 calls
        # used to leave 200 live tokens of 4 hours each).
        older = session.scalars(
            select(Token).where(Token.user_id == user_id, Token.run_id == run_id, Token.revoked_at.is_(None))
        ).all()
        for old in older:
            old.revoked_at = utcnow()
            self.evict(old.token_hash)
        token = issue_token(session, user, run_id=run_id, ttl_seconds=self.token_seconds)
        session.flush()
        expires = session.scalars(select(Token.expires_at).where(Token.token_hash == hash_token(token))).one()
        session.commit()
        return token, expires

    def live(self, user_id: int, run_id: int) -> TeleopSession | None:
        with self._lock:
            s = self._sessions.get((run_id, user_id))
            return s if s is not None and s.alive() else None

    def start(self, session: Session, user_id: int, run_id: int, api: str) -> TeleopSession:
        """The caller's live viewer for the run, started if there is none."""
        live = self.live(user_id, run_id)
        if live is not None:
            return live
        token, expires = self.issue(session, user_id, run_id)
        with self._lock:
            port = _free_port()
            # The token goes in the environment: a command line is anybody's to read in ps.
            cmd = [sys.executable, "-m", "backend.cli", "teleop", "--api", api,
                   "--run", str(run_id), "--host", "127.0.0.1", "--port", str(port),
                   "--idle-timeout", str(self.idle_seconds)]  # fmt: skip
            # A file, not a pipe: a chatty viewer never blocks (closed with its session object).
            errors = tempfile.TemporaryFile()  # noqa: SIM115
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errors, start_new_session=True,
                                    env={**os.environ, TOKEN_ENV: token})  # fmt: skip
            viewer = TeleopSession(run_id, user_id, port, token, hash_token(token), expires, proc, errors)
            self._sessions[(run_id, user_id)] = viewer
        threading.Thread(target=self._reap, args=(viewer,), name=f"teleop-{run_id}", daemon=True).start()
        t_end = time.monotonic() + READY_TIMEOUT
        while time.monotonic() < t_end and viewer.alive() and not _listening(port):
            time.sleep(0.2)
        if not viewer.alive() or not _listening(port):
            if viewer.alive():
                os.killpg(proc.pid, signal.SIGKILL)
            viewer.errors.seek(0)
            err = viewer.errors.read().decode(errors="replace").strip().splitlines()
            self._end(viewer)
            raise RuntimeError(f"the teleop viewer did not start: {err[-1] if err else 'no answer on its port'}")
        return viewer

    def _reap(self, session: TeleopSession) -> None:
        session.process.wait()
        self._end(session)

    def _end(self, session: TeleopSession) -> None:
        """Revoke the session's token once its viewer has stopped."""
        with self._lock:
            if self._sessions.get((session.run_id, session.user_id)) is session:
                del self._sessions[(session.run_id, session.user_id)]
        for attempt in range(1, REVOKE_ATTEMPTS + 1):
            try:
                with transaction(self.factory) as s:
                    tok_id = s.scalars(select(Token.id).where(Token.token_hash == session.token_hash)).first()
                    if tok_id is not None:
                        revoke_token(s, tok_id)  # a session token is never an admin's last
                break
            except Exception:  # the database is briefly away: the token must not outlive its viewer
                log.exception("revoking the token of run %s's viewer failed (try %d)", session.run_id, attempt)
                _pause(min(2.0**attempt, 30.0))
        self.evict(session.token_hash)
        log.info("teleop viewer of run %s stopped; its token is revoked", session.run_id)

    def stop_all(self) -> None:
        with self._lock:
            sessions = list(self._sessions.values())
        for s in sessions:
            if s.alive():
                os.killpg(s.process.pid, signal.SIGTERM)
        for s in sessions:
            try:
                s.process.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(s.process.pid, signal.SIGKILL)
