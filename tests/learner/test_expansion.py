import pytest

from backend.learner.config import FeedbackKind
from backend.learner.expansion import Comparison, expand, ranking_by_grade
from backend.learner.feedback import (
    CantTell,
    Choice,
    PreferenceResponse,
    RankingResponse,
    RatingResponse,
    ResponseError,
    check_response,
    response_from_json,
    response_to_json,
)
from backend.learner.preferences import PreferenceBuffer, TakenAnswer


def _triples(cs: list[Comparison]) -> set[tuple[int, int, float]]:
    return {(c.first, c.second, c.target) for c in cs}


def test_a_preference_is_one_comparison() -> None:
    assert expand(PreferenceResponse(Choice.FIRST), (7, 9)) == [Comparison(7, 9, 1.0)]
    assert expand(PreferenceResponse(Choice.SECOND), (7, 9)) == [Comparison(7, 9, 0.0)]
    assert expand(PreferenceResponse(Choice.EQUAL), (7, 9)) == [Comparison(7, 9, 0.5)]


def test_a_ranking_of_k_clips_is_every_pair_with_ties_at_one_half() -> None:
    # Clips at positions 0..3 are trajectories 10..13; order: 2 best, then 0 and 3 tied, then 1.
    got = expand(RankingResponse(((2,), (0, 3), (1,))), (10, 11, 12, 13))
    assert len(got) == 4 * 3 // 2
    assert _triples(got) == {
        (10, 11, 1.0),
        (10, 12, 0.0),
        (10, 13, 0.5),
        (11, 12, 0.0),
        (11, 13, 0.0),
        (12, 13, 1.0),
    }


def test_a_ranking_of_two_is_the_preference() -> None:
    assert expand(RankingResponse(((1,), (0,))), (3, 4)) == expand(PreferenceResponse(Choice.SECOND), (3, 4))


def test_ratings_compare_within_a_query_and_across_the_round() -> None:
    within = expand(RatingResponse((4, 2, 4)), (1, 2, 3))
    assert _triples(within) == {(1, 2, 1.0), (1, 3, 0.5), (2, 3, 0.0)}
    # Rated earlier in the round, in another query: trajectory 8 at 3, 9 at 2.
    across = expand(RatingResponse((4, 2)), (1, 2), rated_earlier=[(8, 3), (9, 2)])
    assert _triples(across) == {
        (1, 2, 1.0),
        (1, 8, 1.0),
        (1, 9, 1.0),
        (2, 8, 0.0),
    }  # 2 vs 9: equal, unseen side by side


def test_cant_tell_makes_no_comparison_whatever_the_kind() -> None:
    assert expand(CantTell(), (1, 2, 3)) == []
    buf = PreferenceBuffer(100)
    buf.add(TakenAnswer(0, (1, 2, 3), CantTell(), round=0))
    assert buf.counts()["feedback/skip"] == 1 and buf.counts()["feedback/comparisons"] == 0


def test_the_buffer_compares_ratings_across_queries_of_one_round_only() -> None:
    buf = PreferenceBuffer(100)
    buf.add(TakenAnswer(0, (1, 2), RatingResponse((5, 1)), round=0))
    buf.add(TakenAnswer(1, (3, 4), RatingResponse((3, 3)), round=0))
    buf.add(TakenAnswer(2, (5, 6), RatingResponse((2, 4)), round=1))
    # Round 0: (1,2) within, (3,4) within, then 3 and 4 against 1 and 2; round 1 alone.
    assert buf.counts()["feedback/comparisons"] == 1 + 1 + 4 + 1
    assert buf.counts()["feedback/answers"] == 3
    state = buf.state_dict()
    again = PreferenceBuffer(100)
    again.load_state_dict(state)
    assert again.comparisons == buf.comparisons and again.answers == buf.answers


def test_a_checkpoint_of_labelled_pairs_loads() -> None:
    buf = PreferenceBuffer(10)
    buf.load_state_dict({"all": [(0, 1, "first", 0), (2, 3, "skip", 1), (4, 5, "equal", 2)]})
    assert _triples(buf.comparisons) == {(0, 1, 1.0), (4, 5, 0.5)}
    assert buf.counts()["feedback/skip"] == 1


@pytest.mark.parametrize(
    "response",
    [
        PreferenceResponse(Choice.EQUAL),
        RankingResponse(((1,), (0, 2))),
        RatingResponse((1, 5, 3)),
        CantTell(),
    ],
)
def test_json_round_trip(response: object) -> None:
    assert response_from_json(response_to_json(response)) == response  # type: ignore[arg-type]


def test_checks_name_what_is_wrong() -> None:
    with pytest.raises(ResponseError, match="order"):
        check_response(RankingResponse(((0,), (0, 1))), FeedbackKind.RANKING, 3)
    with pytest.raises(ResponseError, match="scores"):
        check_response(RatingResponse((1, 6)), FeedbackKind.RATING, 2)
    with pytest.raises(ResponseError, match="kind"):
        check_response(PreferenceResponse(Choice.FIRST), FeedbackKind.RANKING, 3)
    with pytest.raises(ResponseError, match="choice"):
        response_from_json({"kind": "preference"})
    with pytest.raises(ResponseError, match="kind"):
        response_from_json({"kind": "vote"})
    check_response(CantTell(), FeedbackKind.RATING, 4)


def test_ranking_by_grade_ties_equal_grades() -> None:
    assert ranking_by_grade([1.0, 3.0, 1.0]) == RankingResponse(((1,), (0, 2)))
