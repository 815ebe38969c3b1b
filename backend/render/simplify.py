"""Lighter meshes for rendering: vertex-clustering simplification of a model's meshes.

On a CPU-only machine MuJoCo renders through a software rasteriser, and the Sawyer arm's 68k
mesh faces dominate the time of a frame. Merging the vertices that fall into one grid cell of a
few millimetres (invisible at clip resolution) cuts the faces about threefold. Bodies, joints
and geoms are untouched, so the simplified model takes the same qpos/qvel.
"""

from __future__ import annotations

from typing import Any

import numpy as np

MIN_FACES = 500
"""Meshes with fewer faces are kept as they are."""


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return np.asarray(v @ r.T)


def cluster_vertices(vert: np.ndarray, face: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices per ``cell``-sized grid cell; drop faces that collapse or repeat."""
    keys = np.floor(vert / cell).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    n = int(inverse.max()) + 1
    merged = np.zeros((n, 3))
    np.add.at(merged, inverse, vert)
    merged /= np.bincount(inverse, minlength=n)[:, None]
    faces = inverse[face]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces = faces[keep]
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return merged, faces[np.sort(first)]


def simplified_model(xml_path: str, cell: float) -> Any:
    """Compile ``xml_path`` with every large mesh simplified to ``cell`` metres."""
    import mujoco

    original = mujoco.MjSpec.from_file(xml_path).compile()
    spec = mujoco.MjSpec.from_file(xml_path)  # a fresh spec: a compiled one caches mesh data
    for i, mesh in enumerate(spec.meshes):
        n_faces = int(original.mesh_facenum[i])
        if n_faces < MIN_FACES:
            continue
        va, nv = original.mesh_vertadr[i], original.mesh_vertnum[i]
        fa = original.mesh_faceadr[i]
        # Compiled vertices are centred on the mesh's own frame; undo that so the compiler
        # places the simplified mesh exactly where the original was.
        vert = _rotate(original.mesh_quat[i], original.mesh_vert[va : va + nv].astype(np.float64))
        vert += original.mesh_pos[i]
        vert, face = cluster_vertices(vert, original.mesh_face[fa : fa + n_faces], cell)
        mesh.file = ""
        mesh.scale = [1.0, 1.0, 1.0]
        mesh.uservert = vert.astype(np.float32).reshape(-1).tolist()
        mesh.userface = face.astype(np.int32).reshape(-1).tolist()
        mesh.usernormal = []
        mesh.usertexcoord = []
        mesh.userfacetexcoord = []
    return spec.compile()
