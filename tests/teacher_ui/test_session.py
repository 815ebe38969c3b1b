"""The teleop session without a viewer: the gizmo's handler drives the task, takes are whole
episodes with their physics states, and those states re-create the recorded path."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from backend.envs import METAWORLD_TASKS, make_env
from backend.learner.trajectory import Trajectory
from teacher_ui.app import KEYS
from teacher_ui.session import GRIP_STEPS, NUDGE_METRES, SETTLE_STEPS, Pace, TeleopSession, effector_of
from tests.teacher_ui.driving import button_press_keys, press_button, reach_goal


def replayed_hand_path(task: str, traj: Trajectory) -> np.ndarray:
    """The end effector at every stored state, re-created in a fresh simulator (never stepped)."""
    env = make_env(task, 123)
    mw = env.unwrapped
    mw._last_rand_vec = np.asarray(traj.context)
    mw._freeze_rand_vec = True
    env.reset()
    path = []
    for qpos, qvel in zip(traj.qpos, traj.qvel, strict=True):
        mw.data.qpos[:] = qpos
        mw.data.qvel[:] = qvel
        mujoco.mj_forward(mw.model, mw.data)
        path.append(np.array(mw._get_curr_obs_combined_no_goal()[:3]))  # the hand, as obs[0:3]
    env.close()
    return np.array(path)


@pytest.fixture(scope="module")
def button_take() -> Trajectory:
    s = TeleopSession("button-press", seed=3)
    s.record()
    assert not s.running  # waits for the teacher's first move
    press_button(s, s.move_target)
    take = s.save()
    s.close()
    assert take is not None
    return take


def test_the_gizmo_path_presses_the_button(button_take: Trajectory) -> None:
    assert button_take.success
    assert len(button_take) == 250  # a whole episode
    assert button_take.qpos.shape[0] == button_take.qvel.shape[0] == 251
    assert np.all(np.abs(button_take.actions) <= 1.0)
    assert button_take.context is not None


def test_stored_states_recreate_the_recorded_path(button_take: Trajectory) -> None:
    path = replayed_hand_path("button-press", button_take)
    recorded = np.concatenate([button_take.obs[:, 0:3], button_take.next_obs[-1:, 0:3]])
    # obs are float32: agreement to float32 precision.
    np.testing.assert_allclose(path, recorded, atol=2e-6)
    assert np.linalg.norm(path[-1] - path[0]) > 0.1  # it went somewhere


def test_action_is_the_position_error_over_the_scale() -> None:
    s = TeleopSession("button-press", seed=0)
    eff = s.effector
    hand = eff.position(s.obs)
    a = eff.action(s.obs, hand + np.array([0.005, -0.5, 0.0]), grip=1.0)
    np.testing.assert_allclose(a, [0.5, -1.0, 0.0, 1.0], atol=1e-9)  # scale 0.01 m, clipped, gripper
    far = s.move_target([9.0, 9.0, 9.0])
    np.testing.assert_allclose(far, eff.high)  # the target stays in the workspace
    s.close()


def test_replay_shows_the_takes_states() -> None:
    s = TeleopSession("button-press", seed=5)
    s.record()
    press_button(s, s.move_target)
    take = s.stop()
    assert take is not None
    s.show_state(take, 0)
    np.testing.assert_allclose(s.env.physics_state()[0], take.qpos[0])
    s.show_state(take, 120)
    np.testing.assert_allclose(s.env.physics_state()[0], take.qpos[120])
    assert not s.running
    s.discard()
    assert s.take is None and s.save() is None
    s.close()


def test_point_reach_takes_a_2d_target() -> None:
    s = TeleopSession("point-reach", seed=1)
    assert s.effector.dims == 2 and not s.effector.gripper
    s.record()
    reach_goal(s, s.move_target)
    take = s.save()
    assert take is not None and take.success and take.actions.shape[1] == 2


def test_a_task_without_an_effector_is_refused() -> None:
    with pytest.raises(ValueError, match="cannot be tele-operated"):
        effector_of(make_env("HalfCheetah-v5", 0))


def test_the_display_glides_between_simulation_states() -> None:
    from teacher_ui.scene import PoseInterpolator

    m = PoseInterpolator()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    m.target({1: (np.zeros(3), q)}, now=0.0, duration=0.0)
    assert set(m.frame(0.0)) == {1}
    assert m.frame(0.01) == {}  # nothing moved: nothing sent
    m.target({1: (np.array([1.0, 0.0, 0.0]), q)}, now=1.0, duration=0.05)
    half = m.frame(1.025)[1][0]
    np.testing.assert_allclose(half, [0.5, 0.0, 0.0])
    np.testing.assert_allclose(m.frame(1.2)[1][0], [1.0, 0.0, 0.0])  # arrived, and stays
    assert m.frame(1.3) == {}
    # Quaternions go the short way and stay unit.
    m.target({1: (np.array([1.0, 0.0, 0.0]), -q)}, now=2.0, duration=0.1)
    _, quat = m.frame(2.05).get(1, (None, q))
    assert abs(np.linalg.norm(quat) - 1) < 1e-9


@pytest.mark.parametrize("task", METAWORLD_TASKS)
def test_every_metaworld_task_can_be_driven_and_drawn(task: str) -> None:
    from backend.render.frames import MESH_CELL
    from backend.render.simplify import simplified_model
    from teacher_ui.scene import geom_mesh, visible_geoms

    s = TeleopSession(task, seed=0)
    start = s.effector.position(s.obs)
    s.move_target(start + np.array([0.0, 0.0, 0.05]))
    for _ in range(15):
        s.tick()
    assert s.effector.position(s.obs)[2] > start[2] + 0.02  # the gripper followed the target up
    shapes = visible_geoms(simplified_model(s.env.unwrapped.model_name, MESH_CELL))
    assert len({g.body for g in shapes}) > 10  # the arm's links and the task's objects
    for g in shapes:
        v, f = geom_mesh(g)
        assert len(v) and len(f) and int(f.max()) < len(v)
    s.close()


def test_the_episode_holds_between_moves_so_a_slow_browser_never_loses_a_take() -> None:
    s = TeleopSession("button-press", seed=2)
    assert s.pace is Pace.HOLD
    s.record()
    hand = s.effector.position(s.obs)
    s.move_target(hand + np.array([0.05, 0.0, 0.0]))  # 5 cm: five full-speed steps and a settle
    stepped = 0
    while s.tick():
        stepped += 1
    assert stepped == 5 + SETTLE_STEPS and s.status()["holding"]
    # The teacher takes a long time over the next move: the episode waits for them.
    for _ in range(500):
        assert not s.tick()
    assert s.steps == stepped and s.running and s.recording
    np.testing.assert_allclose(s.effector.position(s.obs)[0], hand[0] + 0.05, atol=0.01)
    s.set_grip(1.0)  # a gripper command is given the steps its fingers need
    assert sum(s.tick() for _ in range(100)) == GRIP_STEPS
    s.set_pace(Pace.REAL_TIME)  # the old way: every tick steps
    assert all(s.tick() for _ in range(20)) and s.steps == stepped + GRIP_STEPS + 20
    s.close()


def test_record_keeps_the_layout_practised_on_and_new_layout_draws_one() -> None:
    for task in ("button-press", "point-reach"):
        s = TeleopSession(task, seed=4)
        s.reset()  # a new layout to practise on
        layout, start = s.env.episode_context(), s.obs.copy()
        s.nudge([s.nudge_size, 0.0, 0.0])
        for _ in range(10):
            s.tick()
        assert s.steps > 0
        s.record()  # the take starts over in that layout, not in a new one
        np.testing.assert_allclose(s.obs, start)
        if layout is not None:
            np.testing.assert_allclose(s.env.episode_context(), layout)
        assert s.steps == 0 and s.recording
        s.reset()  # "New layout" is its own button
        assert not np.allclose(s.obs, start)
        s.close()


def test_keys_nudge_the_target_from_where_it_is() -> None:
    s = TeleopSession("button-press", seed=0)
    t0 = s.target.copy()
    s.nudge([0.0, 0.0, s.nudge_size])  # E: up
    s.nudge([-s.nudge_size, 0.0])  # A: left (a shorter delta moves the first axes)
    np.testing.assert_allclose(s.target, t0 + np.array([-NUDGE_METRES, 0.0, NUDGE_METRES]))
    assert s.running  # a key press starts the episode as a drag does
    s.close()


def test_the_keyboard_plan_presses_the_button() -> None:
    s = TeleopSession("button-press", seed=2)
    keys = button_press_keys(s)
    s.record()
    for key in keys:  # what the viewer's hotkeys call, one press at a time
        s.nudge(np.asarray(KEYS[key][1]) * s.nudge_size)
        while s.tick():
            pass
    assert s.success and s.steps < s.max_steps
    s.close()
