"""Request dependencies: the database session, the caller, their role and their runs."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, replace
from typing import Annotated, TypeVar

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BeforeValidator, Field
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.convertors import IntegerConvertor, register_url_convertor

from backend.service.auth import ClipSigner, hash_token, token_for
from backend.settings import Settings
from storage.artifacts import ArtifactStore
from storage.models import Role, Run, RunAccess, User

T = TypeVar("T")


def _end(session: Session, commit: bool) -> None:
    try:
        if commit:
            session.commit()
    finally:
        session.close()  # rolls back what was not committed


async def get_session(request: Request) -> AsyncIterator[Session]:
    # Async, so that FastAPI opens the session in the event loop: a session connects at its first
    # statement, not here, and a hop to the thread pool per request is felt under load. Its end
    # (the commit) does I/O, and goes to the thread pool, unless the endpoint committed already
    # (:func:`committed`): closing a session that holds no connection does no I/O.
    session: Session = request.app.state.sessionmaker()
    session.begin()
    try:
        yield session
    except BaseException:
        await run_in_threadpool(_end, session, False)
        raise
    if session.in_transaction():
        await run_in_threadpool(_end, session, True)
    else:
        session.close()


async def committed(session: Session, work: Callable[[], T]) -> T:
    """``work()`` and then the commit, in one trip to the thread pool.

    For the endpoints every teacher calls on every answer: a plain (sync) endpoint goes to the
    thread pool for its body and once more for the commit of :data:`SessionDep`, and under load
    each trip is a wait for a thread and for the interpreter lock. An error raised by ``work``
    rolls back, as in any endpoint."""

    def run() -> T:
        out = work()
        session.commit()
        return out

    return await run_in_threadpool(run)


# scope="function": the transaction commits before the response is sent, so an acknowledged
# answer is always in the database.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]


# The app's own objects, read from its state: async, so that FastAPI calls them in the event
# loop and not through the thread pool (a hop per dependency per request, felt under load).
async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


async def get_artifacts(request: Request) -> ArtifactStore:
    store: ArtifactStore = request.app.state.artifacts
    return store


ArtifactsDep = Annotated[ArtifactStore, Depends(get_artifacts)]


async def get_signer(request: Request) -> ClipSigner:
    signer: ClipSigner = request.app.state.signer
    return signer


SignerDep = Annotated[ClipSigner, Depends(get_signer)]

_bearer = HTTPBearer(auto_error=False, description="A token from the admin (printed at first start) or an invitation")


@dataclass(frozen=True)
class Principal:
    """Who a token belongs to: a plain snapshot, safe to cache across sessions."""

    id: int
    name: str
    role: Role

    @classmethod
    def of(cls, user: User) -> Principal:
        return cls(user.id, user.name, user.role)


@dataclass(frozen=True)
class Caller:
    user: Principal
    token_id: int
    """The token the request came with: the signed clip URLs it is given stop with it."""
    session_run: int | None = None
    """The one run of a viewer's session token (it acts as a teacher of that run); None for an
    ordinary token."""

    @property
    def is_admin(self) -> bool:
        return self.user.role is Role.ADMIN

    @property
    def is_oracle(self) -> bool:
        return self.user.role is Role.ORACLE


class CallerCache:
    """Token -> (user, runs) for a few seconds: two fewer database round trips per request.
    A revocation or an invitation takes effect at once on the API process that made it
    (:meth:`evict`) and within ``ttl`` seconds (``TOKEN_CACHE_SECONDS``) on the others."""

    def __init__(self, ttl: float = 5.0) -> None:
        self.ttl = ttl
        self._entries: dict[str, tuple[float, Caller, list[int] | None]] = {}
        self._lock = threading.Lock()

    def get(self, token: str) -> tuple[Caller, list[int] | None] | None:
        with self._lock:
            hit = self._entries.get(token)
        if hit is None or hit[0] < time.monotonic():
            return None
        return hit[1], hit[2]

    def evict(self, token_hash: str | None = None, user_id: int | None = None) -> None:
        """Forget a token (revoked) or every token of a user (their runs changed), at once."""
        with self._lock:
            for key in [k for k, v in self._entries.items() if k == token_hash or v[1].user.id == user_id]:
                del self._entries[key]

    def put(self, token: str, caller: Caller, run_ids: list[int] | None) -> None:
        with self._lock:
            if len(self._entries) > 10_000:
                self._entries.clear()
            self._entries[token] = (time.monotonic() + self.ttl, caller, run_ids)


async def get_caller(
    request: Request,
    session: SessionDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Caller:
    # Async: a cached token is answered in the event loop; only a miss reads the database, in
    # the thread pool.
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "missing bearer token", headers={"WWW-Authenticate": "Bearer"}
        )
    cache: CallerCache = request.app.state.caller_cache
    key = hash_token(credentials.credentials)
    hit = cache.get(key)
    if hit is not None:
        caller, runs = hit
        session.info["ailp_runs"] = (caller.user.id, runs)
        return caller
    found = await run_in_threadpool(caller_of, session, credentials.credentials)
    if found is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "invalid, expired or revoked token", headers={"WWW-Authenticate": "Bearer"}
        )
    caller, runs = found
    cache.put(key, caller, runs)
    session.info["ailp_runs"] = (caller.user.id, runs)
    return caller


def caller_of(session: Session, token: str) -> tuple[Caller, list[int] | None] | None:
    """Who a live token is and the runs it may see (None: all); the one place that decides."""
    found = token_for(session, token)
    if found is None:
        return None
    user, tok = found
    if tok.run_id is not None:
        # A session token (tele-operation): a teacher of its one run, whoever it was issued to.
        caller = Caller(replace(Principal.of(user), role=Role.TEACHER), tok.id, session_run=tok.run_id)
        return caller, [tok.run_id]
    caller = Caller(Principal.of(user), tok.id)
    return caller, _run_ids(session, caller)


CallerDep = Annotated[Caller, Depends(get_caller)]


async def require_admin(caller: CallerDep) -> Caller:
    if not caller.is_admin:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "only the admin may do this")
    return caller


AdminDep = Annotated[Caller, Depends(require_admin)]


def _run_ids(session: Session, caller: Caller) -> list[int] | None:
    if caller.is_admin:
        return None
    return list(
        session.scalars(
            select(RunAccess.run_id).where(RunAccess.user_id == caller.user.id, RunAccess.revoked_at.is_(None))
        )
    )


def visible_run_ids(session: Session, caller: Caller) -> list[int] | None:
    """The runs the caller may see; None means all (admin)."""
    known = session.info.get("ailp_runs")
    if known is not None and known[0] == caller.user.id:
        return list(known[1]) if known[1] is not None else None
    return _run_ids(session, caller)


MAX_INT = 2**31 - 1
"""Largest value of an integer column (PostgreSQL's INTEGER); parameters compared with one are
bounded by it, and a larger one is never sent to the database (SQLite cannot even bind integers
beyond 64 bits)."""
MAX_ID = MAX_INT
"""Largest row id; a larger one names nothing (404)."""


def _integer_text(value: object) -> object:
    # Pydantic would read "0.0" or "1e3" in a query string as an integer; the schema says digits.
    if isinstance(value, str) and not re.fullmatch(rf"-?[0-9]{{1,{MAX_ID_DIGITS}}}", value):
        raise ValueError("must be an integer")
    return value


# Integer query parameters, written in digits, with their ranges in the schema too.
BoundedId = Annotated[int, Field(ge=0, le=MAX_ID), BeforeValidator(_integer_text)]
"""A row id that is compared, not looked up (an event cursor, a pair to leave out)."""
EnvStepsParam = Annotated[int, Field(ge=-1, le=MAX_INT), BeforeValidator(_integer_text)]
UnixTimeParam = Annotated[int, Field(ge=0, le=2**63 - 1), BeforeValidator(_integer_text)]
MAX_RUNS_PAGE = 200
RunsPageLimit = Annotated[int, Field(ge=1, le=MAX_RUNS_PAGE), BeforeValidator(_integer_text)]
"""Runs per page of the runs list."""
IdText = Annotated[int, Field(ge=-(10**30 - 1), le=10**30 - 1), BeforeValidator(_integer_text)]
"""A row id in a query string: any integer of up to 30 digits, as the schema says (one beyond
MAX_ID names nothing: 404; a longer one is refused before it is converted: 422)."""


MAX_ID_DIGITS = 30
"""The most digits an id may be written with, in a path or a query string."""


class _BoundedIntConvertor(IntegerConvertor):
    """``{x:int}`` path segments of at most ``MAX_ID_DIGITS`` digits. Starlette's own matches any
    number of digits and then calls ``int()``, which Python refuses beyond 4,300 digits: a 500,
    before authentication, with a traceback in the log. A longer segment matches no route: 404."""

    regex = f"[0-9]{{1,{MAX_ID_DIGITS}}}"


# Replaces the "int" convertor before any router compiles its paths (the routers import this).
register_url_convertor("int", _BoundedIntConvertor())


def valid_id(row_id: int) -> bool:
    return 1 <= row_id <= MAX_ID


def get_run_for(session: Session, caller: Caller, run_id: int) -> Run:
    run = session.get(Run, run_id) if valid_id(run_id) else None
    allowed = visible_run_ids(session, caller)
    if run is None or (allowed is not None and run_id not in allowed):
        # Not 403: a teacher must not learn which run ids exist.
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} not found")
    return run
