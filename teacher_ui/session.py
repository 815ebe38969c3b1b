"""A tele-operation session: the teacher moves a target, each control tick turns it into an
action and steps the task, and takes are recorded, replayed and saved as demonstrations.

Nothing here imports viser: ``app.py`` binds its controls to these methods (the gizmo's
handler is :meth:`TeleopSession.move_target`), and tests call the same methods.
"""

from __future__ import annotations

import enum
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.envs import make_env
from backend.envs.base import TaskEnv
from backend.envs.metaworld_env import MetaWorldTaskEnv
from backend.envs.point_reach import STEP_SIZE
from backend.learner.rollout import TrajectoryRecorder
from backend.learner.trajectory import Trajectory

DEFAULT_RATE_HZ = 20.0
"""Simulation steps per second by default: a quarter of Meta-World's real time (80 Hz)."""
MAX_RATE_HZ = 80.0
SETTLE_STEPS = 4
"""Steps a move is given beyond those the effector needs to cover its distance at full speed."""
MAX_STEPS_PER_MOVE = 40
GRIP_STEPS = 12
"""Steps a gripper command is given (Meta-World's fingers close over about ten)."""
NUDGE_METRES = 0.02
"""One key press of the target (W/A/S/D, Q/E); point-reach's plane uses its own units."""


class Pace(enum.StrEnum):
    """When the episode's simulation steps."""

    HOLD = "hold"
    """Only while the effector goes to the target the teacher last set: each move is given the
    steps it needs, then the episode holds. A slow browser (a mouse event every few seconds)
    never runs the 250-step episode out while the teacher is still aiming."""
    REAL_TIME = "real-time"
    """Every tick from the first move to the episode's end, at the rate set."""


@dataclass(frozen=True)
class Effector:
    """How a task is driven from a target point: the effector's position in the observation,
    the action scale (metres per unit action per step), and whether there is a gripper."""

    dims: int
    scale: float
    gripper: bool
    low: np.ndarray
    high: np.ndarray
    """The target's workspace (the effector cannot go beyond it)."""

    def position(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs[: self.dims], dtype=np.float64)

    def action(self, obs: np.ndarray, target: np.ndarray, grip: float) -> np.ndarray:
        """The position error over the action scale, clipped to [-1, 1] (and the gripper)."""
        move = np.clip((np.asarray(target) - self.position(obs)) / self.scale, -1.0, 1.0)
        return np.concatenate([move, [grip]]) if self.gripper else move


def effector_of(env: TaskEnv) -> Effector:
    if isinstance(env, MetaWorldTaskEnv):
        mw = env.unwrapped
        return Effector(3, float(mw.action_scale), True, np.array(mw.hand_low), np.array(mw.hand_high))
    if env.name == "point-reach":
        return Effector(2, STEP_SIZE, False, np.full(2, -1.0), np.full(2, 1.0))
    raise ValueError(f"task {env.name!r} cannot be tele-operated (Meta-World tasks and point-reach can)")


class TeleopSession:
    """The live episode and the takes. Every method takes the session's lock: the viewer's
    callbacks and the control loop run in different threads."""

    def __init__(self, task: str, seed: int = 0) -> None:
        self.env = make_env(task, seed)
        self.effector = effector_of(self.env)
        self.lock = threading.RLock()
        self.rate_hz = DEFAULT_RATE_HZ
        self.pace = Pace.HOLD
        self.budget = 0
        """Steps the episode may still take before it holds (Pace.HOLD)."""
        self.grip = -1.0  # open
        self.recorder: TrajectoryRecorder | None = None
        self.take: Trajectory | None = None
        """The last recorded take, until it is saved or discarded."""
        self.saved: list[Trajectory] = []
        self.steps = 0
        self.success = False
        self.running = False
        """Whether ticks step the simulation: from the first move of the target after a reset
        (a person who has just opened the page finds the episode waiting, not over) to the
        episode's end; not during a replay."""
        self.reset()

    # ----- the teacher's controls --------------------------------------------------------
    def reset(self) -> None:
        """A new episode with a new random layout (the task's own reset); no recording."""
        with self.lock:
            # The generator before the draw: restart() draws the same layout again from it.
            self._layout_rng = self.env.get_rng_state()
            self._start_episode()

    def restart(self) -> None:
        """The episode again from its start, in the same layout (what the teacher practised on)."""
        with self.lock:
            self.env.set_rng_state(self._layout_rng)
            self._start_episode()

    def _start_episode(self) -> None:
        self.recorder = None
        self.obs = self.env.reset()
        self.target = self.effector.position(self.obs).copy()
        self.steps, self.success, self.running, self.budget = 0, False, False, 0
        self._fresh = True

    def record(self) -> None:
        """Start a take at the start of the episode, in the layout on screen, so that a
        demonstration is a whole episode of the layout the teacher practised on."""
        with self.lock:
            self.restart()
            self.take = None
            self.recorder = TrajectoryRecorder(self.env, self.obs)

    def move_target(self, position: Any) -> np.ndarray:
        """The gizmo's handler: the effector's target, kept inside the workspace."""
        with self.lock:
            p = np.asarray(position, dtype=np.float64)[: self.effector.dims]
            self.target = np.clip(p, self.effector.low, self.effector.high)
            if self._fresh:  # the episode starts with the first move
                self._fresh, self.running = False, True
            gap = float(np.max(np.abs(self.target - self.effector.position(self.obs))))
            need = math.ceil(gap / self.effector.scale) + SETTLE_STEPS
            self.budget = min(max(self.budget, need), MAX_STEPS_PER_MOVE)
            return self.target.copy()

    def nudge(self, delta: Any) -> np.ndarray:
        """Move the target by ``delta`` (the keyboard's steps), from where it is now."""
        with self.lock:
            d = np.zeros(self.effector.dims)
            given = np.asarray(delta, dtype=np.float64)[: self.effector.dims]
            d[: len(given)] = given
            return self.move_target(self.target + d)

    @property
    def nudge_size(self) -> float:
        """One key press, in the task's units: 2 cm in Meta-World, 5 steps in point-reach."""
        return NUDGE_METRES if self.effector.dims == 3 else 5 * self.effector.scale

    def set_pace(self, pace: Pace) -> None:
        with self.lock:
            self.pace = Pace(pace)

    def set_grip(self, value: float) -> None:
        """-1 open, +1 closed (Meta-World's gripper effort)."""
        with self.lock:
            self.grip = float(np.clip(value, -1.0, 1.0))
            if self.running:
                self.budget = max(self.budget, GRIP_STEPS)

    def set_rate(self, hz: float) -> None:
        with self.lock:
            self.rate_hz = float(np.clip(hz, 1.0, MAX_RATE_HZ))

    def stop(self) -> Trajectory | None:
        """End the take in progress; it becomes the take to save, replay or discard."""
        with self.lock:
            if self.recorder is not None and len(self.recorder) > 0:
                self.take = self.recorder.finish()
            self.recorder = None
            return self.take

    def discard(self) -> None:
        with self.lock:
            self.recorder = None
            self.take = None

    def save(self) -> Trajectory | None:
        """Keep the last take as a demonstration (to upload); returns it."""
        with self.lock:
            take, self.take = self.take, None
            if take is not None:
                self.saved.append(take)
            return take

    # ----- the control loop ------------------------------------------------------------------
    def tick(self) -> bool:
        """One control step, if the episode runs; returns whether it stepped."""
        with self.lock:
            if not self.running:
                return False
            if self.pace is Pace.HOLD:
                if self.budget <= 0:
                    return False  # held at the last target until the teacher moves again
                self.budget -= 1
            action = self.effector.action(self.obs, self.target, self.grip)
            result = self.env.step(action)
            if self.recorder is not None:
                self.recorder.record(action, result)
            self.obs = result.obs
            self.steps += 1
            self.success = self.success or result.success
            if result.terminated or result.truncated:
                self.running = False
                self.stop()
            return True

    @property
    def recording(self) -> bool:
        return self.recorder is not None

    @property
    def max_steps(self) -> int:
        return int(self.env.max_episode_steps)

    def status(self) -> dict[str, Any]:
        with self.lock:
            return {
                "steps": self.steps,
                "max_steps": self.max_steps,
                "success": self.success,
                "recording": self.recording,
                "take": None if self.take is None else {"steps": len(self.take), "success": self.take.success},
                "saved": len(self.saved),
                "running": self.running,
                "holding": self.running and self.pace is Pace.HOLD and self.budget <= 0,
                "fresh": self._fresh,
            }

    # ----- replay ----------------------------------------------------------------------------
    def show_state(self, traj: Trajectory, i: int) -> None:
        """Put the simulation in state ``i`` of ``traj`` (a replay); the episode stops running
        and the next Reset or Record starts a new one."""
        with self.lock:
            self.running, self._fresh = False, False
            self.recorder = None
            if i == 0 and isinstance(self.env, MetaWorldTaskEnv) and traj.context is not None:
                # The take's own layout: Meta-World moves the objects' bodies at reset.
                mw = self.env.unwrapped
                mw._last_rand_vec = np.asarray(traj.context)
                mw._freeze_rand_vec = True
                self.env.reset()
                mw._freeze_rand_vec = False
            if isinstance(self.env, MetaWorldTaskEnv):
                import mujoco

                mw = self.env.unwrapped
                mw.data.qpos[:] = traj.qpos[i]
                mw.data.qvel[:] = traj.qvel[i]
                mujoco.mj_forward(mw.model, mw.data)
            # point-reach has no simulator state to set: its scene is drawn from the observation.
            self.obs = (traj.obs[i] if i < len(traj) else traj.next_obs[-1]).astype(np.float64)

    def close(self) -> None:
        self.env.close()
