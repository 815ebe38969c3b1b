"""Choosing MuJoCo's off-screen GL backend: EGL, falling back to OSMesa.

MuJoCo reads ``MUJOCO_GL`` once, at import, so the choice is made before the first import of
``mujoco`` in the rendering process; the probe runs in a child process because a failing EGL
initialisation cannot be undone in-process.
"""

from __future__ import annotations

import os
import subprocess
import sys

_PROBE = "import mujoco; c = mujoco.GLContext(16, 16); c.make_current(); c.free()"


def _works(backend: str) -> bool:
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60)
    except subprocess.TimeoutExpired:
        return False
    return r.returncode == 0


def choose_gl_backend(preference: str = "auto") -> str:
    """Set ``MUJOCO_GL`` for this process and return it; raises RuntimeError if none works."""
    candidates = ["egl", "osmesa"] if preference == "auto" else [preference]
    for backend in candidates:
        if _works(backend):
            os.environ["MUJOCO_GL"] = backend
            os.environ["PYOPENGL_PLATFORM"] = backend
            return backend
    raise RuntimeError(f"no off-screen GL backend works (tried {', '.join(candidates)}); install libegl1 or libosmesa6")
