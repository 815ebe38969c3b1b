"""``ailp teleop``: a viser app in which a teacher drives the robot and records demonstrations.

The scene is the task's MuJoCo model (its visible geoms, meshes simplified as for clips), one
scene frame per body, moved each frame from the simulation. A transform-controls gizmo is the
end-effector target (a handle in the plane for point-reach); the control loop turns it into
actions (``session.py``) at the rate the teacher sets, and sends the bodies that moved at up to
``DISPLAY_HZ``. Saved takes are uploaded to the run through the HTTP API (``client.py``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.envs.goals import goal_of
from backend.envs.metaworld_env import MetaWorldTaskEnv
from teacher_ui.client import TeachClient, TeleopError
from teacher_ui.scene import PoseInterpolator, PoseTracker, geom_mesh, visible_geoms
from teacher_ui.session import MAX_RATE_HZ, Pace, TeleopSession

DISPLAY_HZ = 60.0
"""Pose updates per second at most (only bodies that moved are sent)."""
_CAMERA = {"position": (0.95, 0.05, 0.6), "look_at": (0.0, 0.62, 0.12)}
"""Frames the arm, the table and the objects in front of it."""
CAMERA_PRESETS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "Front": ((0.0, -0.35, 0.45), (0.0, 0.65, 0.1)),
    "Side": ((1.1, 0.65, 0.2), (0.0, 0.65, 0.1)),
    "Top": ((0.0, 0.649, 1.3), (0.0, 0.65, 0.0)),
}
"""(position, look at) of the views for judging depth: from the robot's front, from its side
(height and reach read directly), and from above (the table plane)."""
TABLE_Z = 0.0
"""The table top in Meta-World's frame: where the drop line from the gripper ends."""
KEYS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "A": ("target -x (red)", (-1.0, 0.0, 0.0)),
    "D": ("target +x (red)", (1.0, 0.0, 0.0)),
    "W": ("target +y (green)", (0.0, 1.0, 0.0)),
    "S": ("target -y (green)", (0.0, -1.0, 0.0)),
    "E": ("target up (blue)", (0.0, 0.0, 1.0)),
    "Q": ("target down (blue)", (0.0, 0.0, -1.0)),
}
"""Keyboard control of the target, along the gizmo's own coloured axes (one nudge a press)."""


@dataclass
class LoopStats:
    """What the benchmark reads: simulation steps, pose batches sent, and the latency from a
    gizmo move to the first pose batch sent after the simulation reacted to it."""

    sim_steps: int = 0
    pose_updates: int = 0
    latencies: list[float] = field(default_factory=list)
    started: float = field(default_factory=time.perf_counter)


def _rgb(rgba: tuple[float, float, float, float]) -> tuple[int, int, int]:
    return (int(rgba[0] * 255), int(rgba[1] * 255), int(rgba[2] * 255))


class TeleopApp:
    def __init__(
        self,
        session: TeleopSession,
        client: TeachClient | None,
        title: str,
        host: str = "127.0.0.1",
        port: int = 8090,
        idle_timeout: float | None = None,
    ) -> None:
        import viser

        self.session = session
        self.client = client
        self.idle_timeout = idle_timeout
        self.stats = LoopStats()
        self.uploaded = 0
        self.message = ""
        self._moved_at: float | None = None
        self._stop = threading.Event()
        self._replaying = threading.Event()
        self._last_activity = time.monotonic()
        self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.position = _CAMERA["position"]
        self.server.initial_camera.look_at = _CAMERA["look_at"]
        self._build_scene()
        self._build_gui(title)
        self.server.on_client_connect(lambda _c: self._touch())
        self._loop = threading.Thread(target=self._run, name="teleop-loop", daemon=True)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    # ----- scene ------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene = self.server.scene
        env = self.session.env
        self._mujoco = isinstance(env, MetaWorldTaskEnv)
        if isinstance(env, MetaWorldTaskEnv):
            from backend.render.frames import MESH_CELL
            from backend.render.simplify import simplified_model

            mw = self._mw = env.unwrapped
            self._data = mw.data
            shapes = visible_geoms(simplified_model(mw.model_name, MESH_CELL))
            self._tracker = PoseTracker([g.body for g in shapes if g.body != 0])
            self._motion = PoseInterpolator()
            self._bodies = {b: scene.add_frame(f"/robot/b{b}", show_axes=False) for b in self._tracker.bodies}
            for k, g in enumerate(shapes):
                verts, faces = geom_mesh(g)
                parent = f"/robot/b{g.body}" if g.body != 0 else "/world"
                scene.add_mesh_simple(
                    f"{parent}/g{k}", verts, faces, color=_rgb(g.rgba), opacity=g.rgba[3] if g.rgba[3] < 1 else None,
                    position=g.pos, wxyz=g.quat, side="double",  # simplified meshes lose some windings
                )  # fmt: skip
            self._goal = scene.add_icosphere("/goal", radius=0.025, color=(40, 200, 70), opacity=0.8)
            scene.add_label("/goal/label", "goal", position=(0.0, 0.0, 0.04))
            start = self.session.target
            # Drawn over the arm (no depth test), so that the z handle never hides in the gripper.
            self.gizmo = scene.add_transform_controls("/target", scale=0.18, disable_rotations=True, position=start,
                                                      depth_test=False, line_width=3.5)  # fmt: skip
            # Where the gripper is over the table: a drop line and its foot, for judging depth.
            self._drop = scene.add_line_segments("/cue/drop", np.zeros((1, 2, 3)), (230, 120, 30), thickness=0.004)
            self._foot = scene.add_icosphere("/cue/foot", radius=0.01, color=(230, 120, 30), opacity=0.8)
        else:
            scene.add_box("/floor", color=(235, 235, 235), dimensions=(2.4, 2.4, 0.01), position=(0, 0, -0.01))
            self._agent = scene.add_icosphere("/agent", radius=0.05, color=(30, 60, 200))
            self._goal = scene.add_icosphere("/goal", radius=0.1, color=(40, 160, 60), opacity=0.4)
            self.gizmo = scene.add_transform_controls(
                "/target", scale=0.3, disable_rotations=True, active_axes=(True, True, False),
                position=(float(self.session.target[0]), float(self.session.target[1]), 0.0),
            )  # fmt: skip
            self.server.initial_camera.position = (0.0, -1.8, 2.2)
            self.server.initial_camera.look_at = (0.0, 0.0, 0.0)

        @self.gizmo.on_update
        def _(_event: Any) -> None:
            self.on_gizmo(self.gizmo.position)

        self._new_state(immediate=True)
        self._update_scene(force=True)

    def _new_state(self, immediate: bool = False) -> None:
        """The simulation moved: the display approaches its new state over one tick."""
        if self._mujoco:
            with self.session.lock:
                poses = self._tracker.poses(self._data)
            self._motion.target(poses, time.perf_counter(), 0.0 if immediate else 1.0 / self.session.rate_hz)

    def on_gizmo(self, position: Any) -> None:
        """What the gizmo calls: the session's target, and the start of a latency sample."""
        self.session.move_target(position)
        self._moved_at = time.perf_counter()
        self._touch()

    def _update_scene(self, force: bool = False) -> int:
        """Send the poses that changed; returns how many nodes were updated."""
        with self.session.lock, self.server.atomic():
            obs = self.session.obs
            if self._mujoco:
                if force:
                    self._motion.forget()
                changed = self._motion.frame(time.perf_counter())
                for b, (pos, quat) in changed.items():
                    self._bodies[b].position = pos
                    self._bodies[b].wxyz = quat
                goal = getattr(self._mw, "_target_pos", None)
                if goal is not None and (force or changed):
                    self._goal.position = np.asarray(goal, dtype=float)
                if force or changed:
                    hand = np.asarray(obs[:3], dtype=float)
                    foot = np.array([hand[0], hand[1], TABLE_Z])
                    self._drop.points = np.stack([hand, foot])[None]
                    self._foot.position = foot
                n = len(changed)
            else:
                self._agent.position = (float(obs[0]), float(obs[1]), 0.05)
                self._goal.position = (float(obs[2]), float(obs[3]), 0.0)
                n = 2
        return n

    # ----- GUI --------------------------------------------------------------------------------
    def _build_gui(self, title: str) -> None:
        gui = self.server.gui
        # Docked at the side and narrow: the panel never covers the scene (960 px and up).
        gui.configure_theme(control_layout="collapsible", control_width="small", show_share_button=False)
        gui.add_markdown(f"**{title}**")
        gui.add_markdown(f"Goal: {goal_of(self.session.env.name)}")
        self._status = gui.add_markdown(self._status_text())
        rec = gui.add_button_group("Take", ("Record", "Stop", "Discard"))
        rec.on_click(lambda e: self._on_take(e.target.value))
        keep = gui.add_button_group("Saved", ("Save", "Replay", "Upload"))
        keep.on_click(lambda e: self._on_keep(e.target.value))
        episode = gui.add_button_group("Episode", ("Start over", "New layout"))
        episode.on_click(lambda e: self._on_episode(e.target.value))
        if self.session.effector.gripper:
            grip = gui.add_button_group("Gripper (Space)", ("Open", "Close"))
            grip.on_click(lambda e: self._act(lambda: self.session.set_grip(1.0 if e.target.value == "Close" else -1)))
        if self._mujoco:
            view = gui.add_button_group("View", tuple(CAMERA_PRESETS))
            view.on_click(lambda e: self.set_view(e.target.value))
        hold = gui.add_checkbox(
            "Wait for me between moves",
            True,
            hint="The robot goes to each target you set, then waits; off: the episode runs on",
        )

        hold.on_update(lambda _e: self._act(lambda: self.session.set_pace(Pace.HOLD if hold.value else Pace.REAL_TIME)))
        rate = gui.add_slider("Steps per second", 1, MAX_RATE_HZ, 1, self.session.rate_hz,
                              hint="Simulation speed while the robot moves; real time is 80 steps/s")  # fmt: skip
        rate.on_update(lambda _e: self._act(lambda: self.session.set_rate(rate.value)))
        keys = " · ".join(f"{k} {what}" for k, (what, _) in KEYS.items())
        gui.add_markdown(f"Keys: {keys}" + (" · Space gripper" if self.session.effector.gripper else ""))
        self._bind_keys()

    def _bind_keys(self) -> None:
        """W/A/S/D and Q/E nudge the target along the gizmo's axes; Space opens or closes the gripper."""
        gui, size = self.server.gui, self.session.nudge_size
        for key, (what, axis) in KEYS.items():
            if self.session.effector.dims == 2 and axis[2] != 0:
                continue
            cmd = gui.add_command(f"Move {what}", hotkey=key)  # type: ignore[arg-type]
            cmd.on_trigger(self._nudger(np.asarray(axis) * size))
        if self.session.effector.gripper:
            grip = gui.add_command("Open or close the gripper", hotkey="space")
            grip.on_trigger(lambda _e: self.toggle_grip())

    def _nudger(self, delta: np.ndarray) -> Any:
        return lambda _event: self.nudge(delta)

    def nudge(self, delta: Any) -> None:
        """A key press: the target moves by ``delta``, and the gizmo with it."""
        self.session.nudge(delta)
        self._moved_at = time.perf_counter()
        self._touch()
        self._reset_gizmo()

    def toggle_grip(self) -> None:
        self._act(lambda: self.session.set_grip(-1.0 if self.session.grip > 0 else 1.0))

    def set_view(self, name: str) -> None:
        """Every viewer's camera to one of the presets."""
        position, look_at = CAMERA_PRESETS[name]
        for client in self.server.get_clients().values():
            client.camera.position = position
            client.camera.look_at = look_at
        self._touch()

    def _on_episode(self, which: str) -> None:
        s = self.session
        if which == "New layout":
            self._act(s.reset, "A new layout: objects and goal re-drawn.")
        else:
            self._act(s.restart, "The episode from its start, same layout.")

    def _act(self, fn: Any, message: str | None = None) -> None:
        self._touch()
        fn()
        self._new_state(immediate=True)  # a reset jumps: nothing to glide through
        if message:
            self.message = message
        self._reset_gizmo()
        self._status.content = self._status_text()

    def _reset_gizmo(self) -> None:
        t = self.session.target
        self.gizmo.position = tuple(t) if len(t) == 3 else (float(t[0]), float(t[1]), 0.0)

    def _on_take(self, which: str) -> None:
        s = self.session
        if which == "Record":
            self._act(s.record, "Recording in this layout.")
        elif which == "Stop":
            self._act(s.stop, "Stopped: Save keeps the take, Replay shows it, Discard drops it.")
        else:
            self._act(s.discard, "Take discarded.")

    def _on_keep(self, which: str) -> None:
        s = self.session
        if which == "Save":
            take = s.save()
            self._act(lambda: None, "Saved; Upload sends it to the run." if take is not None else "No take to save.")
        elif which == "Replay":
            self.replay()
        else:
            self.upload()

    def _status_text(self) -> str:
        st = self.session.status()
        take = st["take"]
        lines = [
            f"Step **{st['steps']} / {st['max_steps']}**, success: **{'yes' if st['success'] else 'no'}**"
            + (" · recording" if st["recording"] else ""),
            f"Take: {take['steps']} steps, {'succeeded' if take['success'] else 'did not succeed'}"
            if take
            else "Take: none",
            f"Saved: {st['saved']} · uploaded: {self.uploaded}",
        ]
        cue = self._alignment()
        if cue:
            lines.append(cue)
        lines += [self._hint(st), self.message]
        return "\n\n".join(line for line in lines if line)

    def _hint(self, st: dict[str, Any]) -> str:
        """What to do next, from the state the episode is in now."""
        if self._replaying.is_set():
            return "Replaying the take."
        ended = st["steps"] >= st["max_steps"] or (st["steps"] > 0 and not st["running"] and not st["fresh"])
        if ended:
            if st["take"]:
                return "The episode has ended: **Save** keeps the take, **Replay** shows it, **Discard** drops it."
            return "The episode has ended: **Start over**, **New layout** or **Record** begins another."
        if st["fresh"]:
            if st["recording"]:
                return "Recording: it starts with your first move (drag the gizmo, or W/A/S/D, Q/E)."
            return "Practise here: drag the gizmo (or W/A/S/D, Q/E); **Record** starts a take in this layout."
        if st["holding"]:
            return "Waiting for your next move" + (" (recording)." if st["recording"] else ".")
        return "Moving to the target" + (" (recording)." if st["recording"] else ".")

    def _alignment(self) -> str:
        """The target's offset from the goal, per axis, in cm (Meta-World tasks)."""
        if not self._mujoco:
            return ""
        goal = getattr(self._mw, "_target_pos", None)
        if goal is None:
            return ""
        d = (np.asarray(self.session.target[:3]) - np.asarray(goal, dtype=float)[:3]) * 100
        return (f"Target to goal: **{float(np.linalg.norm(d)):.1f} cm** (x {d[0]:+.1f}, y {d[1]:+.1f}, "
                f"z {d[2]:+.1f})")  # fmt: skip

    # ----- replay and upload -------------------------------------------------------------------
    def replay(self) -> None:
        """Play the last take (or the last saved one) in the scene, at the simulation rate."""
        s = self.session
        traj = s.take or (s.saved[-1] if s.saved else None)
        if traj is None:
            self._act(lambda: None, "Nothing to replay: record a take first.")
            return

        def play() -> None:
            self._replaying.set()
            try:
                for i in range(len(traj) + 1):
                    if self._stop.is_set():
                        return
                    s.show_state(traj, i)
                    self._new_state(immediate=True)
                    self._update_scene()
                    time.sleep(1.0 / s.rate_hz)
            finally:
                self._replaying.clear()
                self.message = "Replayed. Record, Start over or New layout begins an episode."
                self._status.content = self._status_text()

        threading.Thread(target=play, name="teleop-replay", daemon=True).start()

    def upload(self) -> list[dict[str, Any]]:
        """Upload the saved takes not uploaded yet; returns the stored demonstrations."""
        s = self.session
        pending = s.saved[self.uploaded :]
        if self.client is None or not pending:
            self._act(lambda: None, "Nothing to upload." if self.client else "No run to upload to (no --api).")
            return []
        try:
            stored = self.client.upload(pending, "teleop.npz", s.env.name)
        except TeleopError as exc:
            self._act(lambda: None, f"Upload failed: {exc}")
            return []
        self.uploaded += len(pending)
        ok = sum(1 for d in stored if d.get("success"))
        done = f"Uploaded {len(stored)} demonstration(s), {ok} successful; the learner takes them next."
        self._act(lambda: None, done)
        return stored

    # ----- the loop --------------------------------------------------------------------------
    def _touch(self) -> None:
        self._last_activity = time.monotonic()

    def idle_for(self) -> float:
        return time.monotonic() - self._last_activity

    def _run(self) -> None:
        period = 1.0 / DISPLAY_HZ
        due, last, last_status = 0.0, time.perf_counter(), 0.0
        while not self._stop.is_set():
            now = time.perf_counter()
            due = min(due + (now - last) * self.session.rate_hz, 4.0)  # never a burst after a stall
            last = now
            stepped = 0
            while due >= 1.0 and not self._replaying.is_set():
                due -= 1.0
                stepped += self.session.tick()
            self.stats.sim_steps += stepped
            if stepped:
                self._new_state()
            if not self._replaying.is_set() and self._update_scene():
                self.stats.pose_updates += 1
                if self._moved_at is not None and stepped:
                    self.stats.latencies.append(time.perf_counter() - self._moved_at)
                    self._moved_at = None
            if now - last_status > 0.2:
                self._status.content = self._status_text()
                last_status = now
            if self.server.get_clients():
                self._touch()
            if self.idle_timeout is not None and self.idle_for() > self.idle_timeout:
                self._stop.set()
                break
            time.sleep(max(0.0, period - (time.perf_counter() - now)))

    def start(self) -> TeleopApp:
        self._loop.start()
        return self

    def wait(self) -> None:
        """Until stopped (idle timeout, or stop() from another thread)."""
        while not self._stop.wait(0.5):
            pass

    def stop(self) -> None:
        self._stop.set()
        if self._loop.is_alive():
            self._loop.join(5)
        self.server.stop()
        self.session.close()
