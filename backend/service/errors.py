"""The API's error bodies, one shape per kind, as its OpenAPI schema declares them:

- 422: ``{"detail": [{"loc": [...], "msg": "...", "type": "..."}]}`` (FastAPI's validation shape),
  for request validation and for the service's own checks (a config field, an upload); the
  input is never echoed back (it may be megabytes, or NaN, which JSON cannot carry);
- every other 4xx: ``{"detail": "one sentence"}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel

from backend.learner.config import ConfigError

MAX_MESSAGE = 300
"""Longest message in an error body."""


class ErrorOut(BaseModel):
    detail: str
    """What went wrong, in one sentence."""


def _entry(loc: Sequence[str | int], msg: str, kind: str) -> dict[str, Any]:
    return {"loc": [x if isinstance(x, int) else str(x)[:80] for x in loc][:12], "msg": msg[:MAX_MESSAGE],
            "type": kind}  # fmt: skip


def unprocessable(loc: Sequence[str | int], msg: str) -> HTTPException:
    """A 422 for a field the service itself checked (``loc`` as in FastAPI: ("body", "file"))."""
    return HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, [_entry(loc, msg, "value_error")])


def config_error(exc: ConfigError, base: Sequence[str] = ("body",)) -> HTTPException:
    """A 422 for a learner config error; its message starts with the dotted field name."""
    text = str(exc)
    field, sep, rest = text.partition(": ")
    if sep and " " not in field:
        return unprocessable([*base, *field.split(".")], rest)
    return unprocessable(base, text)


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    detail = [_entry(e.get("loc", ()), str(e.get("msg", "")), str(e.get("type", ""))) for e in exc.errors()[:20]]
    return JSONResponse({"detail": detail}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)


def install(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _validation_error)


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {"model": ErrorOut, "description": "Malformed request (e.g. an unparsable multipart body)"},
    401: {"model": ErrorOut, "description": "Missing, invalid or revoked bearer token"},
    403: {"model": ErrorOut, "description": "The token's role may not do this"},
    404: {"model": ErrorOut, "description": "Not found, or not visible to this token"},
}
"""Declared on every authenticated route."""


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """Further error responses of one route: 409, 413."""
    text = {
        409: "Conflicts with the resource's state",
        413: "The upload is larger than the limit",
        503: "A helper process could not be started",
    }
    return {c: {"model": ErrorOut, "description": text[c]} for c in codes}
