"""Tokens: the admin lists every token and revokes any (the CLI has the same: ``ailp tokens``)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, status

from backend.service.auth import list_tokens, revoke_token
from backend.service.deps import AdminDep, SessionDep, valid_id
from backend.service.errors import ERROR_RESPONSES, responses
from backend.service.schemas import TokenOut

router = APIRouter(prefix="/tokens", tags=["tokens"], responses=ERROR_RESPONSES)


@router.get("", summary="Every token (admin): whose, which runs, revoked or not")
def get_tokens(session: SessionDep, admin: AdminDep, include_revoked: bool = True) -> list[TokenOut]:
    return list_tokens(session, include_revoked)


@router.post(
    "/{token_id:int}/revoke",
    summary="Revoke a token: refused at once here, within TOKEN_CACHE_SECONDS on other API processes",
    responses=responses(409),
)
def revoke(token_id: int, request: Request, session: SessionDep, admin: AdminDep) -> TokenOut:
    try:
        token_hash = revoke_token(session, token_id) if valid_id(token_id) else None
    except ValueError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    if token_hash is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"token {token_id} not found")
    session.flush()
    request.app.state.caller_cache.evict(token_hash=token_hash)
    (info,) = [t for t in list_tokens(session) if t.id == token_id]
    return info
