"""Bearer tokens: random, shown once, stored as SHA-256; the admin is created at first start."""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from datetime import timedelta
from pathlib import Path
from urllib.parse import urlencode

from sqlalchemy import or_, select
from sqlalchemy.orm import Session
from starlette.applications import Starlette
from starlette.requests import Request

from backend.service.schemas import TokenOut
from storage.models import Role, RunAccess, Token, User, utcnow

TOKEN_PREFIX = "ailp_"


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def issue_token(
    session: Session, user: User, token: str | None = None, run_id: int | None = None, ttl_seconds: float | None = None
) -> str:
    """A new token of ``user``; with ``run_id``, a session token for that run only (a teacher's
    rights), and with ``ttl_seconds`` one that expires."""
    token = token or new_token()
    expires = utcnow() + timedelta(seconds=ttl_seconds) if ttl_seconds is not None else None
    session.add(Token(user_id=user.id, token_hash=hash_token(token), prefix=token[:12], run_id=run_id,
                      expires_at=expires))  # fmt: skip
    return token


def create_user(session: Session, name: str, role: Role, token: str | None = None) -> tuple[User, str]:
    user = User(name=name, role=role)
    session.add(user)
    session.flush()
    return user, issue_token(session, user, token)


def ensure_admin(session: Session, token: str | None) -> str | None:
    """Create the admin at first start; returns its token then (to print once), else None."""
    if session.scalars(select(User).where(User.role == Role.ADMIN)).first() is not None:
        return None
    _, tok = create_user(session, "admin", Role.ADMIN, token)
    return tok


def token_for(session: Session, token: str) -> tuple[User, Token] | None:
    """The live (not revoked, not expired) token and its user."""
    row = session.execute(
        select(User, Token)
        .join(Token, Token.user_id == User.id)
        .where(
            Token.token_hash == hash_token(token),
            Token.revoked_at.is_(None),
            or_(Token.expires_at.is_(None), Token.expires_at > utcnow()),
        )
    ).first()
    return (row[0], row[1]) if row is not None else None


def user_for_token(session: Session, token: str) -> User | None:
    found = token_for(session, token)
    return found[0] if found is not None else None


class ClipSigner:
    """Short-lived signed clip URLs, so that a <video> element (which cannot send a bearer
    header) can stream clips the API already authorised."""

    def __init__(self, key: bytes) -> None:
        self.key = key

    @classmethod
    def from_settings(cls, secret: str | None, artifact_dir: Path) -> ClipSigner:
        if secret:
            return cls(secret.encode())
        path = artifact_dir / ".secret_key"
        if not path.exists():
            artifact_dir.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".secret_key.{secrets.token_hex(4)}")
            tmp.write_text(secrets.token_hex(32))
            tmp.chmod(0o600)
            try:
                tmp.rename(path) if not path.exists() else tmp.unlink()
            except OSError:
                tmp.unlink(missing_ok=True)
        return cls(path.read_text().strip().encode())

    def sign(self, trajectory_id: int, token_id: int, ttl_seconds: float = 3600.0) -> tuple[int, str]:
        expires = int(time.time() + ttl_seconds)
        return expires, self._mac(trajectory_id, expires, token_id)

    def url(self, request: Request, trajectory_id: int, token_id: int) -> str:
        """The clip's signed URL as a path on this API, for the caller's token: it plays only
        while that token lives (``clip_token_live``), so a revocation ends it too. Never built
        from the request's Host header: a forged Host would get a valid signature on a foreign
        host."""
        expires, sig = self.sign(trajectory_id, token_id)
        path = request.scope.get("root_path", "") + _clip_path(request.app).format(trajectory_id)
        return f"{path}?{urlencode({'expires': expires, 'tok': token_id, 'sig': sig})}"

    def pseudonym(self, user_id: int) -> str:
        """A teacher's id in exported datasets: stable across this service's exports, so answers
        of one teacher can be told apart and joined, and no name or token leaves."""
        return "teacher-" + hmac.new(self.key, f"teacher:{user_id}".encode(), hashlib.sha256).hexdigest()[:12]

    def _mac(self, trajectory_id: int, expires: int, token_id: int) -> str:
        msg = f"{trajectory_id}:{expires}:{token_id}".encode()
        return hmac.new(self.key, msg, hashlib.sha256).hexdigest()[:32]

    def verify(self, trajectory_id: int, expires: int, token_id: int, signature: str) -> bool:
        return expires >= time.time() and hmac.compare_digest(self._mac(trajectory_id, expires, token_id).encode(),
                                                              signature.encode())  # fmt: skip


_SENTINEL_ID = 9_876_543_210_123


def _clip_path(app: Starlette) -> str:
    """The clip route's path with ``{}`` for its id, resolved once per app (kept in its state):
    ``url_path_for`` walks every route, and this runs for every clip of every query shown."""
    path: str | None = getattr(app.state, "clip_path", None)
    if path is None:
        path = app.url_path_for("get_clip", trajectory_id=_SENTINEL_ID).replace(str(_SENTINEL_ID), "{}")
        app.state.clip_path = path
    return path


def token_live(session: Session, token_id: int) -> bool:
    """Whether the token with this id is neither revoked nor expired (a primary-key read)."""
    tok = session.get(Token, token_id)
    return tok is not None and tok.revoked_at is None and (tok.expires_at is None or tok.expires_at > utcnow())


def list_tokens(session: Session, include_revoked: bool = True) -> list[TokenOut]:
    rows = session.execute(select(Token, User).join(User, User.id == Token.user_id).order_by(Token.id)).all()
    access: dict[int, list[int]] = {}
    live = select(RunAccess.user_id, RunAccess.run_id).where(RunAccess.revoked_at.is_(None))
    for user_id, run_id in session.execute(live.order_by(RunAccess.run_id)):
        access.setdefault(int(user_id), []).append(int(run_id))
    return [
        TokenOut(
            id=t.id,
            user_id=u.id,
            user_name=u.name,
            role=u.role,
            prefix=t.prefix,
            created_at=t.created_at,
            revoked_at=t.revoked_at,
            expires_at=t.expires_at,
            run_ids=access.get(u.id, []),
            run_scope=t.run_id,
            acts_as=Role.TEACHER if t.run_id is not None else u.role,
        )
        for t, u in rows
        if include_revoked or t.revoked_at is None
    ]


def revoke_token(session: Session, token_id: int) -> str | None:
    """Revoke one token; returns its hash (to evict from caches), or None if there is no such
    token. Revoking twice is harmless; the admin's last live token cannot be revoked here
    (``ailp admin-token`` replaces it)."""
    tok = session.get(Token, token_id)
    if tok is None:
        return None
    user = session.get(User, tok.user_id)
    if user is not None and user.role is Role.ADMIN:
        # Only an unexpired token for every run acts as the admin: a viewer's session token (a
        # teacher of one run) or an expired one is no way back in.
        acting = select(Token.id).where(
            Token.user_id == user.id,
            Token.revoked_at.is_(None),
            Token.run_id.is_(None),
            or_(Token.expires_at.is_(None), Token.expires_at > utcnow()),
        )
        live = set(session.scalars(acting))
        if live == {tok.id}:
            raise ValueError("this is the admin's last token; `ailp admin-token` replaces it")
    if tok.revoked_at is None:
        tok.revoked_at = utcnow()
    return tok.token_hash


def revoke_user_tokens(session: Session, user_id: int) -> int:
    """Revoke every live token of a (non-admin) user; returns how many."""
    user = session.get(User, user_id)
    if user is None or user.role is Role.ADMIN:
        return 0
    live = session.scalars(select(Token).where(Token.user_id == user_id, Token.revoked_at.is_(None))).all()
    for t in live:
        t.revoked_at = utcnow()
    return len(live)
