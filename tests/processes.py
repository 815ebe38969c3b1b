"""Helpers for tests (and benchmarks) that start the real service in other processes."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

import httpx

LOOPBACK = "http://127.0.0.1"
"""The base URL of in-process test clients: a host the API answers to by default
(``Settings.allowed_hosts``), as a browser on the machine reaches it."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until(cond: Callable[[], Any], timeout: float, what: str = "a condition", every: float = 0.2) -> Any:
    """Poll ``cond`` until it returns something truthy (returned), or fail after ``timeout`` s."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(every)
    raise AssertionError(f"timed out waiting for {what}")


def wait_healthy(base_url: str, timeout: float = 60) -> None:
    def healthy() -> bool:
        try:
            return httpx.get(f"{base_url}/api/health", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    wait_until(healthy, timeout, "the API")
