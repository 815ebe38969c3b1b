"""What the learner exchanges with a teacher, and the interface every teacher implements.

The learner proposes queries (k >= 2 of its own trajectories, shown as clips) and pulls
whatever responses and demonstrations have arrived; it never blocks on a teacher. A simulated
teacher answers at once; a human behind the web service answers whenever they do.

A response is one of four typed values, and this module is their one definition: the service
stores them as :func:`response_to_json` writes them (``RESPONSE_VERSION``), its API declares
the same shapes, and ``expansion.py`` turns each into the pairwise comparisons the losses use.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from backend.learner.config import FeedbackKind
from backend.learner.explanation import QueryExplanation
from backend.learner.trajectory import Trajectory

RATING_SCALE: tuple[str, ...] = ("fails", "poor", "partly there", "nearly", "succeeds")
"""The rating scale, worst first: score s (1-based) is named ``RATING_SCALE[s - 1]``."""

RESPONSE_VERSION = 1
"""Version of the JSON form of a response (stored with each answer)."""


class Choice(enum.StrEnum):
    """A preference between the two clips of a query."""

    FIRST = "first"
    """The first clip is better."""
    SECOND = "second"
    """The second clip is better."""
    EQUAL = "equal"
    """Equally good: the loss pulls R(xi1) and R(xi2) together (see ``preferences.py``)."""


@dataclass(frozen=True)
class PreferenceResponse:
    choice: Choice


@dataclass(frozen=True)
class RankingResponse:
    order: tuple[tuple[int, ...], ...]
    """Clip positions (0-based, in the query's order), best tier first; the clips of one tier
    are tied. Every position appears exactly once."""


@dataclass(frozen=True)
class RatingResponse:
    scores: tuple[int, ...]
    """One score per clip, in the query's order, from 1 to ``len(RATING_SCALE)``."""


@dataclass(frozen=True)
class CantTell:
    """The teacher cannot tell (any kind): counted, never a comparison."""


Response = PreferenceResponse | RankingResponse | RatingResponse | CantTell

RESPONSE_KIND: dict[type, str] = {
    PreferenceResponse: FeedbackKind.PREFERENCE.value,
    RankingResponse: FeedbackKind.RANKING.value,
    RatingResponse: FeedbackKind.RATING.value,
    CantTell: "cant_tell",
}
"""The ``kind`` discriminator of each response's JSON form."""


class ResponseError(ValueError):
    """A response that does not answer its query; the message names the field."""


def check_response(response: Response, kind: FeedbackKind, clips: int) -> None:
    """Raise :class:`ResponseError` unless ``response`` answers a query of ``kind`` with
    ``clips`` clips."""
    if isinstance(response, CantTell):
        return
    if RESPONSE_KIND[type(response)] != kind.value:
        raise ResponseError(f"kind: this query asks for a {kind.value}, got a {RESPONSE_KIND[type(response)]}")
    if isinstance(response, RankingResponse):
        flat = [p for tier in response.order for p in tier]
        if any(not tier for tier in response.order):
            raise ResponseError("order: a tier is empty")
        if sorted(flat) != list(range(clips)):
            raise ResponseError(f"order: must hold each of the {clips} clips (0 to {clips - 1}) exactly once")
    elif isinstance(response, RatingResponse):
        if len(response.scores) != clips:
            raise ResponseError(f"scores: one score per clip ({clips}), got {len(response.scores)}")
        if any(not 1 <= s <= len(RATING_SCALE) for s in response.scores):
            raise ResponseError(f"scores: each must be 1 to {len(RATING_SCALE)}")
    elif clips != 2:
        raise ResponseError(f"kind: a preference compares 2 clips, this query has {clips}")


def response_to_json(response: Response) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": RESPONSE_KIND[type(response)]}
    if isinstance(response, PreferenceResponse):
        out["choice"] = response.choice.value
    elif isinstance(response, RankingResponse):
        out["order"] = [list(t) for t in response.order]
    elif isinstance(response, RatingResponse):
        out["scores"] = list(response.scores)
    return out


def response_from_json(value: Mapping[str, Any]) -> Response:
    """The inverse of :func:`response_to_json`; :class:`ResponseError` names a bad field."""
    kind = value.get("kind")
    try:
        if kind == "cant_tell":
            return CantTell()
        if kind == FeedbackKind.PREFERENCE.value:
            return PreferenceResponse(Choice(value["choice"]))
        if kind == FeedbackKind.RANKING.value:
            return RankingResponse(tuple(tuple(int(p) for p in tier) for tier in value["order"]))
        if kind == FeedbackKind.RATING.value:
            return RatingResponse(tuple(int(s) for s in value["scores"]))
    except KeyError as exc:
        raise ResponseError(f"{exc.args[0]}: missing") from None
    except (TypeError, ValueError) as exc:
        raise ResponseError(f"{kind}: {exc}") from None
    raise ResponseError(f"kind: must be one of {', '.join(RESPONSE_KIND.values())}, got {kind!r}")


def tally_key(response: Response) -> str:
    """What a response is counted as: a preference by its choice (first, second, equal), the
    others by their kind (ranking, rating, cant_tell)."""
    if isinstance(response, PreferenceResponse):
        return response.choice.value
    return RESPONSE_KIND[type(response)]


def tally_key_of(kind: str, choice: str | None) -> str:
    """``tally_key`` from the two JSON fields it reads, for counts grouped in the database."""
    return choice if kind == RESPONSE_KIND[PreferenceResponse] and choice is not None else kind


@dataclass(frozen=True)
class Query:
    query_id: int
    trajectories: tuple[Trajectory, ...]
    """The clips, in the order they are shown (k >= 2)."""
    kind: FeedbackKind = FeedbackKind.PREFERENCE
    """What the teacher is asked to answer."""
    gold: bool = False
    """A gold query (``gold.py``): its answer measures the teacher; never shown as such."""
    explanation: QueryExplanation | None = None
    """Why the learner asked it (``explanation.py``), made when it was asked."""


@dataclass(frozen=True)
class Answer:
    query_id: int
    response: Response
    trajectories: tuple[Trajectory, ...] | None = field(default=None)
    """The query's trajectories, when it was asked by a learner state that was since lost (a
    worker killed after asking, resumed from an older checkpoint): the learner adopts them."""
    gold: bool = False
    """The answer is to a gold query (known to the learner that asked it; this flag tells a
    learner that adopts it)."""


@runtime_checkable
class FeedbackSource(Protocol):
    """A teacher as the learner sees it."""

    def submit_queries(self, queries: Sequence[Query]) -> None:
        """Ask for responses to these queries. Must not block."""

    def collect_answers(self) -> list[Answer]:
        """Responses that arrived since the last call (possibly none)."""

    def collect_demonstrations(self) -> list[Trajectory]:
        """Demonstrations that arrived since the last call (possibly none)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume this source exactly (random state, pending work)."""

    def load_state_dict(self, state: dict[str, Any]) -> None: ...
