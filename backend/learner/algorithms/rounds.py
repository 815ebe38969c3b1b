"""Query rounds and the labels they bring: shared by every method that asks for preferences.

Pairs are asked every ``feedback.query_interval`` learning steps (the first right after
pre-training) among the most recent ``feedback.pool_size`` trajectories, chosen by the run's
selector from the method's return estimates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from backend.learner.algorithms.base import Algorithm, DemoReading
from backend.learner.feedback import Query
from backend.learner.preferences import Preference, PreferenceBuffer
from backend.learner.query import ScoreFn, UniformSelector

if TYPE_CHECKING:
    from backend.learner.trainer import Trainer


class PreferenceRounds:
    def __init__(self, trainer: Trainer, max_preferences: int) -> None:
        self.t = trainer
        self.prefs = PreferenceBuffer(max_preferences)
        self.next_query_at = 0
        self.next_query_id = 0
        self.pending: dict[int, tuple[int, int]] = {}
        self.asked: set[tuple[int, int]] = set()
        self.fresh = 0
        """Labels taken since the method last asked (``take_fresh``): a round's own pull may
        bring some, so the count, not a pull's return value, says whether any arrived."""

    def due(self) -> bool:
        return self.t.learning_steps >= self.next_query_at

    def ask(self, scores: ScoreFn, uniform: bool = False) -> None:
        """One query round; ``uniform`` overrides the selector (an untrained reward model)."""
        t = self.t
        self.next_query_at += t.cfg.feedback.query_interval
        n = t.cfg.feedback.prefs_per_round
        candidates = t.store.recent_ids(t.cfg.feedback.pool_size)
        if n == 0 or len(candidates) < 2:
            return
        selector = UniformSelector() if uniform else t.selector
        pairs = selector.select(candidates, n, scores, t.rng, self.asked)
        queries = []
        for a, b in pairs:
            qid = self.next_query_id
            self.next_query_id += 1
            self.pending[qid] = (a, b)
            self.asked.add((a, b))
            queries.append(Query(qid, t.store[a], t.store[b]))
        t.feedback.submit_queries(queries)
        self.pull()
        t.log.write({**t.base_record(), "feedback/queries_asked": float(len(queries)), **self.prefs.counts()})

    def pull(self) -> int:
        """Take the labels (and, for its method, the demonstrations) that arrived; returns the
        number of new labels."""
        t = self.t
        new = 0
        for ans in t.feedback.collect_answers():
            pair = self.pending.pop(ans.query_id, None)
            if pair is None and ans.pair is not None:
                pair = (t.store.add(ans.pair[0]), t.store.add(ans.pair[1]))
                t.averager.add({"feedback/adopted_answers": 1.0})
            if pair is None:
                t.averager.add({"feedback/unknown_answers": 1.0})
                continue
            self.prefs.add(Preference(pair[0], pair[1], ans.label, ans.query_id))
            new += 1
        # Demonstrations come with the labels only for a method that reads them at every update
        # (AILP, AIRL); behaviour cloning takes its own at the start, PEBBLE never: none is
        # marked used without being trained on.
        if t.algo.info.demonstrations is DemoReading.ALWAYS:
            t.algo.take_demonstrations()
        self.fresh += new
        return new

    def take_fresh(self) -> int:
        """Labels taken since the last call."""
        n, self.fresh = self.fresh, 0
        return n

    def metrics(self) -> dict[str, float]:
        return {**{k: float(v) for k, v in self.prefs.counts().items()}, "feedback/pending": float(len(self.pending))}

    def state_dict(self) -> dict[str, Any]:
        # The keys of checkpoints written before methods were plug-ins: they still resume.
        return {
            "prefs": self.prefs.state_dict(),
            "next_query_at": self.next_query_at,
            "next_query_id": self.next_query_id,
            "pending": dict(self.pending),
            "asked": sorted(self.asked),
            "fresh_labels": self.fresh,
        }

    def load_state_dict(self, s: dict[str, Any]) -> None:
        self.prefs.load_state_dict(s["prefs"])
        self.next_query_at = int(s["next_query_at"])
        self.next_query_id = int(s["next_query_id"])
        self.pending = {int(k): (int(v[0]), int(v[1])) for k, v in s["pending"].items()}
        self.asked = {(int(a), int(b)) for a, b in s["asked"]}
        self.fresh = int(s.get("fresh_labels", 0))


class AsksPreferences(Algorithm):
    """A method that takes feedback through query rounds: their schedule, counts and state."""

    def __init__(self, trainer: Trainer, max_preferences: int) -> None:
        super().__init__(trainer)
        self.rounds = PreferenceRounds(trainer, max_preferences)

    def on_learning_start(self) -> None:
        self.rounds.next_query_at = 0  # the first round right after pre-training

    def on_finish(self) -> None:
        self.rounds.pull()

    def labels(self) -> int:
        return len(self.rounds.prefs.all)

    def pending(self) -> int:
        return len(self.rounds.pending)

    def metrics(self) -> dict[str, float]:
        return self.rounds.metrics() if self.info.uses_preferences else {}

    def state_dict(self) -> dict[str, Any]:
        return self.rounds.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rounds.load_state_dict(state)
