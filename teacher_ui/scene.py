"""The visible geometry of a MuJoCo model, as a browser scene needs it: per body, its geoms with
their shape, colour and pose in the body; and each display frame, the poses of the bodies that
moved (interpolated between simulation steps).

Nothing here imports viser: the app (``app.py``) turns these into scene nodes, and tests check
them against MuJoCo directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

VISIBLE_GROUPS = (0, 1, 2)
"""The geom groups MuJoCo's own viewer shows; Meta-World puts collision shapes in others."""

_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)


@dataclass(frozen=True)
class GeomShape:
    body: int
    kind: str
    """box, sphere, capsule, cylinder, ellipsoid, plane or mesh."""
    size: tuple[float, float, float]
    """MuJoCo's geom_size: half-extents, radius and half-length, ..."""
    rgba: tuple[float, float, float, float]
    pos: tuple[float, float, float]
    """Pose in its body's frame."""
    quat: tuple[float, float, float, float]
    """(w, x, y, z)."""
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


_KINDS = {0: "plane", 2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}


def _rgba(model: Any, i: int) -> tuple[float, float, float, float]:
    rgba = tuple(float(v) for v in model.geom_rgba[i])
    mat = int(model.geom_matid[i])
    # MuJoCo uses the material's colour when the geom keeps the default one.
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = tuple(float(v) for v in model.mat_rgba[mat])
    return rgba  # type: ignore[return-value]


def visible_geoms(model: Any) -> list[GeomShape]:
    shapes = []
    for i in range(model.ngeom):
        kind = _KINDS.get(int(model.geom_type[i]))
        rgba = _rgba(model, i)
        if kind is None or int(model.geom_group[i]) not in VISIBLE_GROUPS or rgba[3] <= 0.01:
            continue
        vertices = faces = None
        if kind == "mesh":
            m = int(model.geom_dataid[i])
            va, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
            fa, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
            vertices = np.asarray(model.mesh_vert[va : va + nv], dtype=np.float32)
            faces = np.asarray(model.mesh_face[fa : fa + nf], dtype=np.uint32)
        shapes.append(
            GeomShape(
                body=int(model.geom_bodyid[i]),
                kind=kind,
                size=tuple(float(v) for v in model.geom_size[i]),  # type: ignore[arg-type]
                rgba=rgba,
                pos=tuple(float(v) for v in model.geom_pos[i]),  # type: ignore[arg-type]
                quat=tuple(float(v) for v in model.geom_quat[i]),  # type: ignore[arg-type]
                vertices=vertices,
                faces=faces,
            )
        )
    return shapes


class PoseTracker:
    """The world poses of the bodies that carry visible geoms."""

    def __init__(self, bodies: list[int]) -> None:
        self.bodies = sorted(set(bodies))

    def poses(self, data: Any) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        return {b: (np.array(data.xpos[b]), np.array(data.xquat[b])) for b in self.bodies}


def _sphere(rx: float, ry: float, rz: float, rings: int = 10, segments: int = 16) -> tuple[np.ndarray, np.ndarray]:
    theta = np.linspace(0, np.pi, rings + 1)
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    verts = np.stack([rx * np.sin(t) * np.cos(p), ry * np.sin(t) * np.sin(p), rz * np.cos(t)], -1).reshape(-1, 3)
    faces = []
    for r in range(rings):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, c, b), (b, c, d)]
    return verts, np.array(faces)


def _tube(radius: float, half: float, segments: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along z."""
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(phi), radius * np.sin(phi)], -1)
    verts = np.concatenate(
        [np.c_[ring, np.full(segments, -half)], np.c_[ring, np.full(segments, half)], [[0, 0, -half], [0, 0, half]]]
    )
    faces = []
    bottom, top = 2 * segments, 2 * segments + 1
    for s in range(segments):
        n = (s + 1) % segments
        faces += [(s, n, s + segments), (n, n + segments, s + segments)]  # the side
        faces += [(bottom, n, s), (top, s + segments, n + segments)]  # the caps
    return verts, np.array(faces)


def primitive_mesh(kind: str, size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a MuJoCo primitive in its geom frame (MuJoCo's sizes: half-extents, radius,
    half-length; cylinders and capsules along z)."""
    a, b, c = size
    if kind in ("box", "plane"):
        if kind == "plane":  # a zero size is an infinite plane: a floor of 2 m will do
            a, b, c = a or 1.0, b or 1.0, 0.001
        corners = np.array([[x, y, z] for x in (-a, a) for y in (-b, b) for z in (-c, c)], dtype=float)
        quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        faces = [(q[0], q[1], q[2]) for q in quads] + [(q[0], q[2], q[3]) for q in quads]
        return corners, np.array(faces)
    if kind == "sphere":
        return _sphere(a, a, a)
    if kind == "ellipsoid":
        return _sphere(a, b, c)
    if kind == "cylinder":
        return _tube(a, b)
    if kind == "capsule":
        tv, tf = _tube(a, b)
        parts = [(tv, tf)]
        for sign in (-1.0, 1.0):
            sv, sf = _sphere(a, a, a)
            parts.append((sv + np.array([0.0, 0.0, sign * b]), sf))
        all_v: list[np.ndarray] = []
        all_f: list[np.ndarray] = []
        for v, f in parts:
            all_f.append(f + sum(len(x) for x in all_v))
            all_v.append(v)
        return np.concatenate(all_v), np.concatenate(all_f)
    raise ValueError(f"no mesh for a {kind} geom")


def geom_mesh(g: GeomShape) -> tuple[np.ndarray, np.ndarray]:
    if g.kind == "mesh":
        assert g.vertices is not None and g.faces is not None
        return g.vertices, g.faces
    v, f = primitive_mesh(g.kind, g.size)
    return v.astype(np.float32), f.astype(np.uint32)


class PoseInterpolator:
    """Body poses for a display faster than the simulation: each new simulation state is
    approached from what is on screen over one simulation tick, so that a 20-steps/s episode
    still moves at the display's rate. ``frame`` returns only the bodies that moved."""

    def __init__(self, tolerance: float = 1e-5) -> None:
        self.tolerance = tolerance
        self._from: dict[int, np.ndarray] = {}
        self._to: dict[int, np.ndarray] = {}
        self._shown: dict[int, np.ndarray] = {}
        self._t0 = 0.0
        self._duration = 0.0

    def target(self, poses: dict[int, tuple[np.ndarray, np.ndarray]], now: float, duration: float) -> None:
        """A new state to reach in ``duration`` seconds (0: at once)."""
        for b, (pos, quat) in poses.items():
            key = np.concatenate([pos, quat])
            self._from[b] = self._shown.get(b, key)
            self._to[b] = key
        self._t0, self._duration = now, duration

    def frame(self, now: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        alpha = 1.0 if self._duration <= 0 else min(1.0, (now - self._t0) / self._duration)
        out = {}
        for b, to in self._to.items():
            frm = self._from[b]
            pose = frm + alpha * (to - frm)
            q = pose[3:]
            if np.dot(frm[3:], to[3:]) < 0:  # the short way round (q and -q are one rotation)
                q = frm[3:] + alpha * (-to[3:] - frm[3:])
            pose = np.concatenate([pose[:3], q / np.linalg.norm(q)])
            last = self._shown.get(b)
            if last is None or float(np.max(np.abs(last - pose))) > self.tolerance:
                self._shown[b] = pose
                out[b] = (pose[:3], pose[3:])
        return out

    def forget(self) -> None:
        """Send every pose at the next frame (a client that just connected)."""
        self._shown.clear()
