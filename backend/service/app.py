"""The FastAPI application: one router per resource under /api, OpenAPI at /docs."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from contextlib import AbstractContextManager, asynccontextmanager, nullcontext

from fastapi import FastAPI
from starlette.middleware.trustedhost import TrustedHostMiddleware

from backend.service import errors
from backend.service.auth import ClipSigner, ensure_admin
from backend.service.deps import CallerCache
from backend.service.routers import (
    clips,
    datasets,
    demonstrations,
    exports,
    health,
    me,
    metrics,
    queries,
    runs,
    teachers,
    teleop,
    tokens,
)
from backend.service.teleop import TeleopSessions
from backend.service.web import ResponseHeaders, install_docs, install_method_errors, install_ui
from backend.settings import Settings
from storage.artifacts import ArtifactStore
from storage.db import make_engine, make_sessionmaker, migrate, transaction

API_PREFIX = "/api"


def create_app(
    settings: Settings | None = None, companions: Callable[[], AbstractContextManager[None]] | None = None
) -> FastAPI:
    """The app on ``settings``' database. ``companions``, if given, is entered for the app's
    lifetime (``ailp serve`` starts and stops its training workers with it)."""
    settings = settings or Settings()
    engine = make_engine(settings.database_url)
    migrate(engine)
    factory = make_sessionmaker(engine)
    with transaction(factory) as s:
        admin_token = ensure_admin(s, settings.admin_token)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        with companions() if companions is not None else nullcontext():
            yield
        app.state.teleop.stop_all()
        engine.dispose()

    app = FastAPI(
        title="AILP Teach",
        version="0.1.0",
        description="Teach a simulated robot by demonstrations and preferences (AILP).",
        lifespan=lifespan,
        # Our own routes (web.install_docs): served offline, and private unless PUBLIC_DOCS.
        docs_url=None,
        redoc_url=None,
        openapi_url=None,
    )
    errors.install(app)
    app.add_middleware(ResponseHeaders)
    # Outermost: a request for a foreign Host is refused before anything else reads it.
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=settings.allowed_hosts)
    install_docs(app, settings.public_docs)
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessionmaker = factory
    app.state.artifacts = ArtifactStore(settings.artifact_dir)
    app.state.signer = ClipSigner.from_settings(settings.secret_key, settings.artifact_dir)
    app.state.new_admin_token = admin_token
    app.state.caller_cache = CallerCache(settings.token_cache_seconds)
    app.state.teleop = TeleopSessions(
        factory, settings.teleop_idle_seconds, settings.teleop_token_seconds,
        lambda token_hash: app.state.caller_cache.evict(token_hash=token_hash),
    )  # fmt: skip
    for r in (health, me, runs, teachers, exports, datasets, queries, clips, demonstrations, metrics, tokens, teleop):
        app.include_router(r.router, prefix=API_PREFIX)
    install_method_errors(app)
    if (settings.frontend_dir / "index.html").is_file():
        install_ui(app, settings.frontend_dir)  # after the API routes: /api/... never reaches the UI
    return app
