"""Frames of a stored trajectory, re-created from its physics states (never re-simulated)."""

from __future__ import annotations

import abc
from collections.abc import Iterator
from typing import Any

import numpy as np

from backend.learner.trajectory import Trajectory


class FrameRenderer(abc.ABC):
    """Renders the states of trajectories of one task at one size; close() frees GL."""

    def __init__(self, width: int, height: int) -> None:
        self.width = width
        self.height = height

    @abc.abstractmethod
    def frames(self, traj: Trajectory, stride: int) -> Iterator[np.ndarray]:
        """(H, W, 3) uint8 frames of states 0, stride, 2*stride, ... and the last state."""

    def close(self) -> None:  # noqa: B027 - optional hook
        pass

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def state_indices(n_states: int, stride: int) -> list[int]:
    idx = list(range(0, n_states, stride))
    if idx[-1] != n_states - 1:
        idx.append(n_states - 1)
    return idx


class MuJoCoFrameRenderer(FrameRenderer):
    """MuJoCo off-screen rendering from a free camera (upright; Meta-World's named cameras
    are defined upside down)."""

    def __init__(
        self,
        model: Any,
        data: Any,
        width: int,
        height: int,
        camera: dict[str, Any],
        fast: bool,
        prepare: Any = None,
    ) -> None:
        import mujoco

        super().__init__(width, height)
        self._mujoco = mujoco
        self.model, self.data = model, data
        if fast:
            model.vis.quality.offsamples = 0
        # The off-screen buffer must hold the frame.
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        self._renderer = mujoco.Renderer(model, height, width)
        if fast:
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                self._renderer.scene.flags[flag] = 0
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = camera["lookat"]
        self._camera.distance = camera["distance"]
        self._camera.azimuth = camera["azimuth"]
        self._camera.elevation = camera["elevation"]
        self._track_body: int | None = camera.get("track_body")
        self._prepare = prepare

    def frames(self, traj: Trajectory, stride: int) -> Iterator[np.ndarray]:
        mj = self._mujoco
        if self._prepare is not None:
            self._prepare(traj)
        nq, nv = self.model.nq, self.model.nv
        if traj.qpos.shape[1] != nq or traj.qvel.shape[1] != nv:
            raise ValueError(f"trajectory states ({traj.qpos.shape[1]}, {traj.qvel.shape[1]}) do not fit ({nq}, {nv})")
        base_lookat = np.array(self._camera.lookat)
        for i in state_indices(len(traj.qpos), stride):
            self.data.qpos[:] = traj.qpos[i]
            self.data.qvel[:] = traj.qvel[i]
            mj.mj_forward(self.model, self.data)
            if self._track_body is not None:
                self._camera.lookat[0] = base_lookat[0] + self.data.xpos[self._track_body][0]
            self._renderer.update_scene(self.data, camera=self._camera)
            yield self._renderer.render()
        self._camera.lookat[:] = base_lookat

    def close(self) -> None:
        self._renderer.close()


class PointReachFrameRenderer(FrameRenderer):
    """The 2-D reacher drawn directly (it has no MuJoCo model): goal ring, agent disc, trail."""

    def frames(self, traj: Trajectory, stride: int) -> Iterator[np.ndarray]:
        h, w = self.height, self.width
        yy, xx = np.mgrid[0:h, 0:w]
        scale = min(h, w) / 2.4

        def to_px(p: np.ndarray) -> tuple[float, float]:
            return w / 2 + p[0] * scale, h / 2 - p[1] * scale

        goal = traj.obs[0, 2:4]
        gx, gy = to_px(goal)
        ring = np.abs(np.hypot(xx - gx, yy - gy) - 0.1 * scale) < 2.0
        positions = np.concatenate([traj.obs[:, 0:2], traj.next_obs[-1:, 0:2]])
        trail = np.zeros((h, w), dtype=bool)
        for i in state_indices(len(positions), stride):
            frame = np.full((h, w, 3), 245, dtype=np.uint8)
            frame[ring] = (40, 160, 60)
            px, py = to_px(positions[i])
            trail |= np.hypot(xx - px, yy - py) < 2.0
            frame[trail] = (150, 170, 220)
            frame[np.hypot(xx - px, yy - py) < 0.05 * scale] = (30, 60, 200)
            yield frame


MESH_CELL = 0.006
"""Vertex-clustering cell (metres) of the fast renderer's simplified meshes: below a pixel at
the default clip size, and about a third of the faces (``simplify.py``)."""
_METAWORLD_CAMERA = {"lookat": (0.0, 0.72, 0.18), "distance": 1.15, "azimuth": 140.0, "elevation": -25.0}
"""The gripper and the task's objects wherever a reset puts them, without the empty table around."""
_TASK_CAMERAS: dict[str, dict[str, Any]] = {
    # The button is small: closer, and from the side, so that a teacher sees its stem and how
    # far it went into its housing (from the front the gripper hides it at the press).
    "button-press": {"lookat": (0.0, 0.78, 0.12), "distance": 0.9, "azimuth": 180.0, "elevation": -20.0},
}


def metaworld_camera(task: str) -> dict[str, Any]:
    return _TASK_CAMERAS.get(task, _METAWORLD_CAMERA)


def make_frame_renderer(
    task: str, width: int, height: int, fast: bool = True, simplify: bool | None = None
) -> FrameRenderer:
    """A renderer for ``task``; MuJoCo tasks need ``MUJOCO_GL`` chosen first (see ``gl.py``).

    ``fast``: no shadows, reflections or multisampling; ``simplify`` (default: as ``fast``):
    Meta-World meshes simplified (``simplify.py``)."""
    from backend.envs import make_env
    from backend.envs.metaworld_env import MetaWorldTaskEnv

    if width % 2 or height % 2:
        raise ValueError(f"clip size must be even for yuv420p, got {width}x{height}")
    env = make_env(task, 0)
    if task == "point-reach":
        return PointReachFrameRenderer(width, height)
    if isinstance(env, MetaWorldTaskEnv):
        import mujoco

        mw = env.unwrapped
        model, data = mw.model, mw.data
        if fast if simplify is None else simplify:
            from backend.render.simplify import simplified_model

            model = simplified_model(mw.model_name, MESH_CELL)
            data = mujoco.MjData(model)

        def prepare(traj: Trajectory) -> None:
            # Put the episode's objects and goal where its reset drew them (Meta-World moves
            # bodies and sites of the model itself).
            if traj.context is not None:
                mw._last_rand_vec = np.asarray(traj.context)
                mw._freeze_rand_vec = True
                env.reset()
                mw._freeze_rand_vec = False
            if model is not mw.model:
                for name in ("body_pos", "body_quat", "site_pos", "site_quat"):
                    getattr(model, name)[:] = getattr(mw.model, name)

        return MuJoCoFrameRenderer(model, data, width, height, metaworld_camera(task), fast, prepare)
    unwrapped: Any = getattr(env, "unwrapped", None)
    model = getattr(unwrapped, "model", None)
    if model is None:
        raise ValueError(f"task {task!r} has no MuJoCo model to render")
    env.reset()
    import mujoco

    # Frame the robot, not the (infinite) floor: its non-plane geoms' bounding radii.
    robot = [i for i in range(model.ngeom) if model.geom_type[i] != mujoco.mjtGeom.mjGEOM_PLANE]
    size = float(np.max(model.geom_rbound[robot])) * 4.0 if robot else float(model.stat.extent)
    camera: dict[str, Any] = {"lookat": (0.0, 0.0, 0.5), "distance": max(2.5, 2.5 * size), "azimuth": 90.0}
    camera["elevation"] = -15.0
    if model.nbody > 1:
        camera["track_body"] = 1  # follow the robot's root body (HalfCheetah runs away)
    return MuJoCoFrameRenderer(model, unwrapped.data, width, height, camera, fast)
