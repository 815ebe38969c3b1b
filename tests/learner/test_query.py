import numpy as np

from backend.learner.query import EntropySelector, UniformSelector, preference_entropy


def test_entropy_selection_picks_the_maximum_entropy_pair() -> None:
    scores = {0: 0.0, 1: 5.0, 2: 5.1, 3: -4.0, 4: 9.0}
    fn = lambda ids: np.array([scores[i] for i in ids])  # noqa: E731
    pairs = EntropySelector().select(list(scores), 1, fn, np.random.default_rng(0), set())
    # The closest returns (1, 2) give P near 1/2: maximal entropy.
    assert pairs == [(1, 2)]
    brute = max(
        ((a, b) for a in scores for b in scores if a < b),
        key=lambda p: preference_entropy(np.array(scores[p[0]]), np.array(scores[p[1]])),
    )
    assert pairs[0] == brute


def test_entropy_selection_ranks_and_skips_asked_pairs() -> None:
    scores = {0: 0.0, 1: 0.1, 2: 1.0, 3: 3.0}
    fn = lambda ids: np.array([scores[i] for i in ids])  # noqa: E731
    pairs = EntropySelector().select(list(scores), 3, fn, np.random.default_rng(0), {(0, 1)})
    assert (0, 1) not in pairs
    ent = [preference_entropy(np.array(scores[a]), np.array(scores[b])) for a, b in pairs]
    assert ent == sorted(ent, reverse=True)
    assert pairs[0] == (1, 2)


def test_uniform_selection_gives_distinct_unasked_pairs() -> None:
    rng = np.random.default_rng(0)
    pairs = UniformSelector().select(list(range(6)), 10, lambda ids: np.zeros(len(ids)), rng, {(0, 1)})
    assert len(pairs) == 10 and len(set(pairs)) == 10 and (0, 1) not in pairs
    assert all(a < b for a, b in pairs)
    assert UniformSelector().select([0], 5, lambda ids: np.zeros(len(ids)), rng, set()) == []
