"""``distinct``: what the preference losses use to run each trajectory of a minibatch once."""

import torch

from backend.learner.trajectory_store import distinct


def test_distinct_keeps_first_seen_order_and_maps_every_mention_back() -> None:
    ids = [5, 2, 5, 7, 2, 2, 9]
    unique, where = distinct(ids, torch.device("cpu"))
    assert unique == [5, 2, 7, 9]
    assert where.dtype == torch.long
    assert [unique[k] for k in where.tolist()] == ids
    values = torch.tensor([float(i) * 10 for i in unique])  # a per-trajectory quantity
    assert values[where].tolist() == [float(i) * 10 for i in ids]


def test_distinct_of_nothing_is_nothing() -> None:
    unique, where = distinct([], torch.device("cpu"))
    assert unique == [] and where.shape == (0,)


def test_groups_cut_ids_in_order_into_runs_of_at_most_the_steps_given() -> None:
    import numpy as np

    from backend.learner.trajectory import Trajectory
    from backend.learner.trajectory_store import TrajectoryStore

    store = TrajectoryStore(torch.device("cpu"))
    for steps in (3, 4, 2, 6, 1):
        z = np.zeros(steps)
        store.add(
            Trajectory(
                obs=np.zeros((steps, 2)),
                actions=np.zeros((steps, 1)),
                next_obs=np.zeros((steps, 2)),
                rewards=z,
                successes=z,
                terminated=z,
                qpos=np.zeros((steps + 1, 1)),
                qvel=np.zeros((steps + 1, 1)),
            )
        )
    assert store.groups([0, 1, 2, 3, 4], 7) == [[0, 1], [2], [3, 4]]  # 7, 2, 7 steps
    assert store.groups([3, 0, 4], 5) == [[3], [0, 4]]  # 6 steps alone: longer than the limit
    assert store.groups([2, 2, 1], 100) == [[2, 2, 1]]
    assert store.groups([], 5) == []
