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


def test_k_clip_queries_grow_greedily_by_summed_pair_entropy() -> None:
    # Two clusters of near-equal estimates: {0, 1, 2} near 0 and {3, 4, 5} near 10.
    scores = {0: 0.0, 1: 0.05, 2: 0.1, 3: 10.0, 4: 10.05, 5: 10.1}
    fn = lambda ids: np.array([scores[i] for i in ids])  # noqa: E731
    queries = EntropySelector().select(list(scores), 2, fn, np.random.default_rng(0), set(), k=3)
    assert [sorted(q) for q in queries] == [[0, 1, 2], [3, 4, 5]] or [sorted(q) for q in queries] == [
        [3, 4, 5],
        [0, 1, 2],
    ]
    # Brute force over every triple: the first query is the most valuable.
    from itertools import combinations

    def value(q: tuple[int, ...]) -> float:
        return sum(float(preference_entropy(np.array(scores[a]), np.array(scores[b]))) for a, b in combinations(q, 2))

    best = max(value(q) for q in combinations(scores, 3))
    assert value(queries[0]) >= best - 1e-9
    # Asked queries (sorted ids) are not asked again.
    again = EntropySelector().select(list(scores), 2, fn, np.random.default_rng(0), {(0, 1, 2), (3, 4, 5)}, k=3)
    assert len(again) == 2 and not {tuple(sorted(q)) for q in again} & {(0, 1, 2), (3, 4, 5)}


def test_uniform_k_clip_queries_are_distinct_subsets() -> None:
    rng = np.random.default_rng(1)
    queries = UniformSelector().select(list(range(8)), 15, lambda ids: np.zeros(len(ids)), rng, set(), k=4)
    assert len(queries) == 15 and len({tuple(sorted(q)) for q in queries}) == 15
    assert all(len(set(q)) == 4 for q in queries)
    assert UniformSelector().select([0, 1, 2], 2, lambda ids: np.zeros(len(ids)), rng, set(), k=4) == []
