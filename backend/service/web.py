"""What the API adds to every response (security headers), and the offline API docs."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Request, status
from fastapi.exception_handlers import http_exception_handler
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.service.deps import get_caller

CSP = "; ".join(
    [
        "default-src 'self'",
        "script-src 'self'",
        "style-src 'self'",
        "img-src 'self' data: blob:",
        "media-src 'self' blob:",
        "connect-src 'self'",
        "font-src 'self'",
        "object-src 'none'",
        "base-uri 'self'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    ]
)
"""The UI's policy: only its own files, no inline scripts, never inside another site's frame."""
DOCS_CSP = CSP.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'")
"""Swagger UI sets inline styles (its scripts are still only the API's own files)."""

SECURITY_HEADERS = {
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
    "x-frame-options": "DENY",
    "cross-origin-opener-policy": "same-origin",
}


class ResponseHeaders:
    """The headers every response gets: the security headers (a route's own win), and how long
    the app took to start the response (``Server-Timing: app;dur=ms``, which browsers' developer
    tools show: the handler and its commit, without the network or the client, so a latency
    measured outside can be told from the server's share of it). Pure ASGI (no buffering), so
    that event streams and range requests pass through as is."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        csp = DOCS_CSP if scope["path"] in ("/docs", "/docs/") else CSP

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {k.lower() for k, _ in headers}
                for k, v in (*SECURITY_HEADERS.items(), ("content-security-policy", csp)):
                    if k.encode() not in present:
                        headers.append((k.encode(), v.encode()))
                ms = (time.perf_counter() - start) * 1000
                headers.append((b"server-timing", f"app;dur={ms:.1f}".encode()))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, with_headers)


DOCS_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>AILP Teach API</title>
<link rel="stylesheet" href="/docs-assets/swagger-ui.css"></head>
<body><div id="swagger-ui"></div>
<script src="/docs-assets/swagger-ui-bundle.js"></script>
<script src="/docs-assets/init.js"></script>
</body></html>"""


def install_ui(app: FastAPI, directory: Path) -> None:
    """The built browser UI at /, as a GET route after the API's (a mount at / would also
    answer the API's paths for methods they do not have, with a wrong ``Allow``)."""
    files = StaticFiles(directory=directory, html=True)

    @app.get(UI_ROUTE, include_in_schema=False)
    async def ui(path: str, request: Request) -> Response:
        if path == "api" or path.startswith("api/"):
            if _allowed_methods(request):  # e.g. GET on a POST-only endpoint
                raise HTTPException(status.HTTP_405_METHOD_NOT_ALLOWED)
            raise HTTPException(status.HTTP_404_NOT_FOUND, "no such API endpoint")
        return await files.get_response(path, request.scope)


UI_ROUTE = "/{path:path}"


def _allowed_methods(request: Request) -> list[str]:
    """The methods some API route fully matches ``request``'s path with."""
    methods = []
    for method in ("GET", "POST", "PUT", "PATCH", "DELETE"):
        scope = {**request.scope, "method": method}
        for route in request.app.router.routes:
            if getattr(route, "path", None) == UI_ROUTE:
                continue
            if route.matches(scope)[0] is Match.FULL:
                methods.append(method)
                break
    return methods


async def _method_not_allowed(request: Request, exc: Exception) -> Response:
    """405 with ``Allow`` listing every method of the path, not only the first route's."""
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code != status.HTTP_405_METHOD_NOT_ALLOWED:
        return await http_exception_handler(request, exc)
    allowed = _allowed_methods(request)
    if not allowed:  # no API path of that shape (e.g. a non-numeric id): nothing is there
        return JSONResponse({"detail": "Not Found"}, status_code=status.HTTP_404_NOT_FOUND)
    return JSONResponse({"detail": "Method Not Allowed"}, status_code=405, headers={"Allow": ", ".join(allowed)})


def install_method_errors(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _method_not_allowed)


def install_docs(app: FastAPI, public: bool) -> None:
    """``/docs`` (Swagger UI from the UI build's ``docs-assets``) and ``/openapi.json``; the
    schema needs a token unless ``public`` (the page signs its requests with the UI's token)."""
    router = APIRouter(include_in_schema=False)
    deps: list[Any] = [] if public else [Depends(get_caller)]

    @router.get("/openapi.json", dependencies=deps)
    def openapi(request: Request) -> JSONResponse:
        return JSONResponse(request.app.openapi())

    @router.get("/docs")
    def docs() -> HTMLResponse:
        return HTMLResponse(DOCS_HTML)

    app.include_router(router)
