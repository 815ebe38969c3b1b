import numpy as np
import pytest

from backend.envs import UnknownTaskError, make_env, validate_task
from backend.envs.metaworld_env import METAWORLD_TASKS
from backend.learner.rollout import rollout


def _random_policy(rng: np.random.Generator, dim: int):  # type: ignore[no-untyped-def]
    return lambda _obs: rng.uniform(-1, 1, dim)


@pytest.mark.parametrize("task", METAWORLD_TASKS)
def test_metaworld_tasks_have_250_step_episodes_with_physics_states(task: str) -> None:
    env = make_env(task, seed=0)
    assert env.max_episode_steps == 250 and env.obs_dim == 39 and env.act_dim == 4
    traj = rollout(env, _random_policy(np.random.default_rng(0), env.act_dim))
    assert len(traj) == 250
    assert traj.obs.shape == (250, 39) and traj.actions.shape == (250, 4)
    assert traj.rewards.shape == (250,) and traj.successes.shape == (250,)
    assert traj.qpos.shape[0] == 251 and traj.qvel.shape[0] == 251
    assert np.abs(np.diff(traj.qpos, axis=0)).sum() > 0, "physics state must change over the episode"
    env.close()


def test_metaworld_positions_redrawn_at_every_reset_and_reproducible() -> None:
    env = make_env("button-press", seed=3)
    goals = [env.reset()[36:39].copy() for _ in range(3)]
    objs = [env.reset()[4:7].copy() for _ in range(3)]
    assert not np.allclose(goals[0], goals[1]) and not np.allclose(objs[0], objs[1])
    env.seed(11)
    first = [env.reset()[4:7].copy() for _ in range(3)]
    env.seed(11)
    again = [env.reset()[4:7].copy() for _ in range(3)]
    np.testing.assert_array_equal(np.stack(first), np.stack(again))
    other = make_env("button-press", seed=3)
    other.seed(11)
    np.testing.assert_array_equal(other.reset()[4:7], first[0])


def test_metaworld_rng_state_roundtrip() -> None:
    env = make_env("door-open", seed=0)
    env.reset()
    state = env.get_rng_state()
    a = env.reset()
    env.set_rng_state(state)
    np.testing.assert_array_equal(env.reset(), a)


def test_success_is_any_step() -> None:
    env = make_env("point-reach", seed=0)
    traj = rollout(env, env.scripted_expert().act)  # type: ignore[union-attr]
    assert traj.success and traj.successes.any()


def test_halfcheetah_and_other_gym_ids() -> None:
    env = make_env("HalfCheetah-v5", seed=0)
    assert env.obs_dim == 17 and env.act_dim == 6
    obs = env.reset()
    res = env.step(np.zeros(6))
    assert res.obs.shape == obs.shape
    qpos, qvel = env.physics_state()
    assert qpos.shape == (9,) and qvel.shape == (9,)
    env.seed(5)
    o1 = env.reset()
    env.seed(5)
    np.testing.assert_array_equal(env.reset(), o1)
    env.close()
    pend = make_env("Pendulum-v1", seed=0)
    assert pend.act_dim == 1 and pend.max_episode_steps == 200
    pend.close()


def test_unknown_task_names_the_known_ones() -> None:
    with pytest.raises(UnknownTaskError, match="button-press"):
        validate_task("button-smash")
    assert validate_task("button-press-v3") == "button-press"
