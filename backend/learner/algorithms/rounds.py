"""Query rounds and the responses they bring: shared by every method that asks a teacher.

Queries of ``feedback.clips_per_query`` clips are asked every ``feedback.query_interval``
learning steps (the first right after pre-training) among the most recent
``feedback.pool_size`` trajectories, chosen by the run's selector from the method's return
estimates; each response is expanded into comparisons (``expansion.py``) as it is taken.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from backend.learner.algorithms.base import Algorithm, DemoReading
from backend.learner.explanation import StepRewardFn, explain
from backend.learner.feedback import Query, Response
from backend.learner.gold import gold_score, pick_gold
from backend.learner.imported import IMPORTED, ImportedFeedback
from backend.learner.preferences import PreferenceBuffer, TakenAnswer
from backend.learner.query import ScoreFn, UniformSelector

if TYPE_CHECKING:
    from backend.learner.trainer import Trainer


class PreferenceRounds:
    def __init__(self, trainer: Trainer, max_preferences: int) -> None:
        self.t = trainer
        self.prefs = PreferenceBuffer(max_preferences)
        self.next_query_at = 0
        self.next_query_id = 0
        self.pending: dict[int, tuple[int, ...]] = {}
        """Query id -> the trajectory ids of its clips, for queries not answered yet."""
        self.round_of: dict[int, int] = {}
        """Query id -> its round, for pending queries (ratings compare within a round)."""
        self.rounds_asked = 0
        self.asked: set[tuple[int, ...]] = set()
        self.imported = 0
        """Answers adopted from a dataset at the start (``init_from``)."""
        self.fresh = 0
        """Labels taken since the method last asked (``take_fresh``): a round's own pull may
        bring some, so the count, not a pull's return value, says whether any arrived."""
        self.gold_pending: set[int] = set()
        """Query ids of the pending gold queries."""
        self.gold_credit = 0.0
        """The gold queries owed so far (gold_rate x queries asked), less those asked."""
        self.gold = {"asked": 0, "answered": 0, "score": 0.0}
        """Gold queries asked, answered (can't tell excluded), and the sum of their scores."""

    def due(self) -> bool:
        return self.t.learning_steps >= self.next_query_at

    def ask(self, scores: ScoreFn, step_rewards: StepRewardFn, uniform: bool = False) -> None:
        """One query round; ``uniform`` overrides the selector (an untrained reward model).
        ``step_rewards`` gives the per-step learned reward each query's explanation shows."""
        t = self.t
        self.next_query_at += t.cfg.feedback.query_interval
        fb = t.cfg.feedback
        candidates = t.store.recent_ids(fb.pool_size)
        if fb.prefs_per_round == 0 or len(candidates) < fb.clips_per_query:
            return
        selector = UniformSelector() if uniform else t.selector
        gold = self._gold_queries(candidates) if fb.gold_rate > 0 else []
        taken = self.asked | {tuple(sorted(g)) for g in gold} if gold else self.asked
        chosen = selector.select(candidates, fb.prefs_per_round - len(gold), scores, t.rng, taken, fb.clips_per_query)
        asked = [(ids, False) for ids in chosen] + [(ids, True) for ids in gold]
        if gold:  # gold queries take random places in the round, so the queue does not tell them apart
            asked = [asked[i] for i in t.rng.permutation(len(asked))]
        rule = "uniform" if isinstance(selector, UniformSelector) else fb.selection.value
        value = getattr(selector, "value", None)
        queries = []
        for ids, is_gold in asked:
            qid = self.next_query_id
            self.next_query_id += 1
            self.pending[qid] = ids
            self.round_of[qid] = self.rounds_asked
            self.asked.add(tuple(sorted(ids)))
            if is_gold:
                self.gold_pending.add(qid)
            why = explain(ids, scores, step_rewards, rule, value)
            queries.append(Query(qid, tuple(t.store[i] for i in ids), fb.kind, gold=is_gold, explanation=why))
        self.rounds_asked += 1
        t.feedback.submit_queries(queries)
        self.pull()
        t.log.write({**t.base_record(), "feedback/queries_asked": float(len(queries)), **self.prefs.counts()})

    def _gold_queries(self, candidates: list[int]) -> list[tuple[int, ...]]:
        """This round's gold queries: the rate's share of the round, carried over in fractions."""
        t, fb = self.t, self.t.cfg.feedback
        self.gold_credit += fb.gold_rate * fb.prefs_per_round
        returns = [t.store[i].true_return for i in candidates]
        out: list[tuple[int, ...]] = []
        while self.gold_credit >= 1.0 and len(out) < fb.prefs_per_round:
            taken = self.asked | {tuple(sorted(g)) for g in out}
            ids = pick_gold(candidates, returns, fb.clips_per_query, t.rng, taken)
            if ids is None:  # the credit waits for a pool with a clear margin
                break
            out.append(ids)
            self.gold_credit -= 1.0
        self.gold["asked"] += len(out)
        return out

    def _score_gold(self, ids: tuple[int, ...], response: Response) -> None:
        score = gold_score(response, [self.t.store[i].true_return for i in ids])
        if score is not None:
            self.gold["answered"] += 1
            self.gold["score"] += score

    def pull(self) -> int:
        """Take the responses (and, for its method, the demonstrations) that arrived; returns the
        number of new responses."""
        t = self.t
        new = 0
        for ans in t.feedback.collect_answers():
            ids = self.pending.pop(ans.query_id, None)
            rnd = self.round_of.pop(ans.query_id, -1)
            if ids is None and ans.trajectories is not None:
                ids = tuple(t.store.add(traj) for traj in ans.trajectories)
                t.averager.add({"feedback/adopted_answers": 1.0})
            if ids is None:
                t.averager.add({"feedback/unknown_answers": 1.0})
                continue
            if ans.query_id in self.gold_pending or ans.gold:
                self.gold_pending.discard(ans.query_id)
                self._score_gold(ids, ans.response)
                if not t.cfg.feedback.gold_trains:
                    continue
            self.prefs.add(TakenAnswer(ans.query_id, ids, ans.response, rnd))
            new += 1
        # Demonstrations come with the labels only for a method that reads them at every update
        # (AILP, AIRL); behaviour cloning takes its own at the start, PEBBLE never: none is
        # marked used without being trained on.
        if t.algo.info.demonstrations is DemoReading.ALWAYS:
            t.algo.take_demonstrations()
        self.fresh += new
        return new

    def adopt(self, imported: ImportedFeedback) -> int:
        """An exported run's answers, as if they had been this run's first rounds: their
        trajectories join the store (never asked about again), their rounds come before the
        run's own, and the first reward update reads them. Returns the answers taken."""
        t = self.t
        ids = []
        for traj in imported.trajectories:
            traj.meta[IMPORTED] = imported.source
            ids.append(t.store.add(traj))
        rounds = sorted({a.round for a in imported.answers if a.round >= 0})
        renumbered = {r: i for i, r in enumerate(rounds)}
        for a in imported.answers:
            qid = self.next_query_id
            self.next_query_id += 1
            clips = tuple(ids[c] for c in a.clips)
            self.asked.add(tuple(sorted(clips)))
            self.prefs.add(TakenAnswer(qid, clips, a.response, renumbered.get(a.round, -1)))
        self.rounds_asked += len(rounds)
        self.imported += len(imported.answers)
        self.fresh += len(imported.answers)
        return len(imported.answers)

    def take_fresh(self) -> int:
        """Responses taken since the last call."""
        n, self.fresh = self.fresh, 0
        return n

    def metrics(self) -> dict[str, float]:
        return {
            **{k: float(v) for k, v in self.prefs.counts().items()},
            "feedback/pending": float(len(self.pending)),
            "feedback/imported_answers": float(self.imported),
            **self.gold_metrics(),
        }

    def gold_metrics(self) -> dict[str, float]:
        if not self.t.cfg.feedback.gold_rate and not self.gold["asked"]:
            return {}
        answered = self.gold["answered"]
        out = {"feedback/gold_asked": float(self.gold["asked"]), "feedback/gold_answered": float(answered)}
        if answered:
            out["feedback/gold_accuracy"] = self.gold["score"] / answered
        return out

    def state_dict(self) -> dict[str, Any]:
        # The keys of checkpoints written before methods were plug-ins: they still resume.
        return {
            "prefs": self.prefs.state_dict(),
            "next_query_at": self.next_query_at,
            "next_query_id": self.next_query_id,
            "pending": {q: list(ids) for q, ids in self.pending.items()},
            "round_of": dict(self.round_of),
            "rounds_asked": self.rounds_asked,
            "asked": sorted(self.asked),
            "fresh_labels": self.fresh,
            "imported_answers": self.imported,
            "gold_pending": sorted(self.gold_pending),
            "gold_credit": self.gold_credit,
            "gold": dict(self.gold),
        }

    def load_state_dict(self, s: dict[str, Any]) -> None:
        self.prefs.load_state_dict(s["prefs"])
        self.next_query_at = int(s["next_query_at"])
        self.next_query_id = int(s["next_query_id"])
        self.pending = {int(k): tuple(int(i) for i in v) for k, v in s["pending"].items()}
        self.round_of = {int(k): int(v) for k, v in s.get("round_of", {}).items()}
        self.rounds_asked = int(s.get("rounds_asked", 0))
        self.asked = {tuple(int(i) for i in ids) for ids in s["asked"]}
        self.fresh = int(s.get("fresh_labels", 0))
        self.imported = int(s.get("imported_answers", 0))
        self.gold_pending = {int(q) for q in s.get("gold_pending", [])}
        self.gold_credit = float(s.get("gold_credit", 0.0))
        self.gold = {"asked": 0, "answered": 0, "score": 0.0, **s.get("gold", {})}


class AsksPreferences(Algorithm):
    """A method that takes feedback through query rounds: their schedule, counts and state."""

    def __init__(self, trainer: Trainer, max_preferences: int) -> None:
        super().__init__(trainer)
        self.rounds = PreferenceRounds(trainer, max_preferences)

    def on_learning_start(self) -> None:
        self.rounds.next_query_at = 0  # the first round right after pre-training

    def on_finish(self) -> None:
        self.rounds.pull()

    def take_import(self, imported: ImportedFeedback) -> dict[str, float]:
        counts = super().take_import(imported)
        taken = self.rounds.adopt(imported) if self.info.uses_preferences else 0
        return {**counts, "feedback/imported_answers": float(taken)}

    def labels(self) -> int:
        return len(self.rounds.prefs.answers)

    def pending(self) -> int:
        return len(self.rounds.pending)

    def metrics(self) -> dict[str, float]:
        return self.rounds.metrics() if self.info.uses_preferences else {}

    def state_dict(self) -> dict[str, Any]:
        return self.rounds.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rounds.load_state_dict(state)
