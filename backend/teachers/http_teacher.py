"""``ailp oracle``: a simulated teacher that teaches through the HTTP API, as a person would.

It fetches the next query with its token, judges its clips by their true returns (which only
oracle tokens can read) with any simulated teacher, and answers it: a preference, a ranking or
a rating, whatever the query asks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import httpx
import numpy as np

from backend.learner.config import FeedbackKind
from backend.learner.feedback import response_to_json
from backend.teachers.simulated import SimulatedTeacher


class TeacherError(RuntimeError):
    pass


@dataclass
class HttpTeacherStats:
    answered: int = 0
    conflicts: int = 0
    waits: int = 0


class HttpTeacher:
    def __init__(self, api: str, token: str, teacher: SimulatedTeacher, run_id: int | None = None) -> None:
        self.client = httpx.Client(base_url=api.rstrip("/"), headers={"Authorization": f"Bearer {token}"}, timeout=30)
        self.teacher = teacher
        self.run_id = run_id
        self.stats = HttpTeacherStats()

    def close(self) -> None:
        self.client.close()

    def _get(self, path: str, **params: Any) -> Any:
        r = self.client.get(path, params={k: v for k, v in params.items() if v is not None})
        if r.status_code >= 400:
            raise TeacherError(f"GET {path}: {r.status_code} {r.text}")
        return r.json()

    def run_finished(self) -> bool:
        if self.run_id is None:
            return False
        return self._get(f"/api/runs/{self.run_id}")["status"] in ("completed", "stopped", "failed")

    def step(self) -> bool:
        """Answer one query; False if none was ready."""
        nxt = self._get("/api/queries/next", run_id=self.run_id)
        q = nxt["query"]
        if q is None:
            return False
        returns = [clip["true_return"] for clip in q["clips"]]
        if any(r is None for r in returns):
            raise TeacherError("--token: this token cannot read true returns (invite it with role 'oracle')")
        if self.teacher.params.gamma != 1.0:  # a myopic teacher weighs each step
            rewards = self._get(f"/api/queries/{q['id']}/rewards")
            returns = [self.teacher.judged_rewards(np.asarray(r)) for r in rewards["clips"]]
        response = self.teacher.respond(FeedbackKind(q["kind"]), [float(r) for r in returns])
        body = {"response": response_to_json(response), "time_taken_ms": 0}
        r = self.client.post(f"/api/queries/{q['id']}/answer", json=body)
        if r.status_code == 409:
            self.stats.conflicts += 1
            return True
        if r.status_code >= 400:
            raise TeacherError(f"answer {q['id']}: {r.status_code} {r.text}")
        self.stats.answered += 1
        return True

    def teach(self, max_labels: int | None, idle_exit: float | None, poll: float = 0.25) -> HttpTeacherStats:
        idle_since = time.monotonic()
        while max_labels is None or self.stats.answered < max_labels:
            if self.step():
                idle_since = time.monotonic()
                continue
            if self.run_finished():
                break
            if idle_exit is not None and time.monotonic() - idle_since > idle_exit:
                break
            self.stats.waits += 1
            time.sleep(poll)
        return self.stats
