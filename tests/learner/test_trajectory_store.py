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
