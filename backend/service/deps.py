"""Request dependencies: the database session, the caller, their role and their runs."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.service.auth import ClipSigner, user_for_token
from backend.settings import Settings
from storage.artifacts import ArtifactStore
from storage.models import Role, Run, RunAccess, User


def get_session(request: Request) -> Iterator[Session]:
    factory = request.app.state.sessionmaker
    with factory() as session, session.begin():
        yield session


# scope="function": the transaction commits before the response is sent, so an acknowledged
# answer is always in the database.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


def get_artifacts(request: Request) -> ArtifactStore:
    store: ArtifactStore = request.app.state.artifacts
    return store


ArtifactsDep = Annotated[ArtifactStore, Depends(get_artifacts)]


def get_signer(request: Request) -> ClipSigner:
    signer: ClipSigner = request.app.state.signer
    return signer


SignerDep = Annotated[ClipSigner, Depends(get_signer)]

_bearer = HTTPBearer(auto_error=False, description="A token from the admin (printed at first start) or an invitation")


@dataclass(frozen=True)
class Caller:
    user: User

    @property
    def is_admin(self) -> bool:
        return self.user.role is Role.ADMIN

    @property
    def is_oracle(self) -> bool:
        return self.user.role is Role.ORACLE


def get_caller(
    session: SessionDep, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> Caller:
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "missing bearer token", headers={"WWW-Authenticate": "Bearer"}
        )
    user = user_for_token(session, credentials.credentials)
    if user is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "invalid or revoked token", headers={"WWW-Authenticate": "Bearer"}
        )
    return Caller(user)


CallerDep = Annotated[Caller, Depends(get_caller)]


def require_admin(caller: CallerDep) -> Caller:
    if not caller.is_admin:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "only the admin may do this")
    return caller


AdminDep = Annotated[Caller, Depends(require_admin)]


def visible_run_ids(session: Session, caller: Caller) -> list[int] | None:
    """The runs the caller may see; None means all (admin)."""
    if caller.is_admin:
        return None
    return list(session.scalars(select(RunAccess.run_id).where(RunAccess.user_id == caller.user.id)))


def get_run_for(session: Session, caller: Caller, run_id: int) -> Run:
    run = session.get(Run, run_id)
    allowed = visible_run_ids(session, caller)
    if run is None or (allowed is not None and run_id not in allowed):
        # Not 403: a teacher must not learn which run ids exist.
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"run {run_id} not found")
    return run
