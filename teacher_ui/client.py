"""The teleop app's side of the HTTP API: the run it records for, and demonstration uploads
(the same endpoint and ``.npz`` format as any upload)."""

from __future__ import annotations

import io
import tempfile
from pathlib import Path
from typing import Any

import httpx

from backend.learner.trajectory import Trajectory, save_trajectories


class TeleopError(RuntimeError):
    """The service refused or could not be reached; the message says why."""


def _detail(resp: httpx.Response) -> str:
    try:
        body = resp.json()
    except ValueError:
        return resp.text[:300]
    detail = body.get("detail", body) if isinstance(body, dict) else body
    if isinstance(detail, list):  # FastAPI's validation errors
        return "; ".join(f"{'.'.join(map(str, d.get('loc', [])))}: {d.get('msg')}" for d in detail)
    return str(detail)[:300]


class TeachClient:
    def __init__(self, api: str, token: str, run_id: int, timeout: float = 30.0) -> None:
        self.run_id = run_id
        auth = {"Authorization": f"Bearer {token}"}
        self.http = httpx.Client(base_url=api.rstrip("/"), headers=auth, timeout=timeout)

    def _call(self, method: str, path: str, **kwargs: Any) -> Any:
        try:
            resp = self.http.request(method, path, **kwargs)
        except httpx.HTTPError as exc:
            raise TeleopError(f"{self.http.base_url}: {type(exc).__name__}: {exc}") from None
        if resp.status_code >= 400:
            raise TeleopError(f"{method} {path}: {resp.status_code} {_detail(resp)}")
        return resp.json() if resp.content else None

    def run(self) -> dict[str, Any]:
        """The run (its task); a token without access to it gets a clear error."""
        return dict(self._call("GET", f"/api/runs/{self.run_id}"))

    def demonstrations(self) -> list[dict[str, Any]]:
        return list(self._call("GET", f"/api/runs/{self.run_id}/demonstrations"))

    def upload(self, demos: list[Trajectory], name: str, task: str) -> list[dict[str, Any]]:
        """Upload takes as one ``.npz``; returns the stored demonstrations (with ``success``)."""
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "teleop.npz"
            save_trajectories(path, demos, {"task": task, "source": "teleop"})
            payload = io.BytesIO(path.read_bytes())
        files = {"file": (name, payload, "application/octet-stream")}
        return list(self._call("POST", f"/api/runs/{self.run_id}/demonstrations", files=files))

    def close(self) -> None:
        self.http.close()
