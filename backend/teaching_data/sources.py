"""A run folder (``ailp train --out``) as a teaching dataset, and what every source shares: the
dataset's description from a run's config, and the oracle's answer beside the teacher's."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from backend.envs import make_env
from backend.learner.config import FeedbackKind, RunConfig
from backend.learner.feedback import RESPONSE_KIND, CantTell, Response, response_from_json
from backend.learner.trajectory import Trajectory
from backend.teachers import make_teacher
from backend.teaching_data.records import AnsweredQuery, DatasetInfo, Episode, EpisodeInfo, EpisodeSource


def dataset_info(cfg: RunConfig, source: str, name: str, config: dict[str, Any], licence: str) -> DatasetInfo:
    env = make_env(cfg.task, 0)
    try:
        low, high = env.native_action_bounds()
        return DatasetInfo(
            task=cfg.task,
            env_id=env.env_id,
            method=cfg.method.value,
            obs_dim=env.obs_dim,
            act_dim=env.act_dim,
            action_low=tuple(float(x) for x in np.asarray(low)),
            action_high=tuple(float(x) for x in np.asarray(high)),
            source=source,
            name=name,
            config=config,
            licence=licence,
        )
    finally:
        env.close()


class OracleJudge:
    """What the oracle teacher (true returns, no noise) would have answered, query after query:
    one judge per export, so that its relative scale (ratings) is the export's own."""

    def __init__(self) -> None:
        self.teacher = make_teacher("oracle", 0)

    def __call__(self, kind: FeedbackKind, returns: Sequence[float | None]) -> Response | None:
        """None where a clip has no true return to judge by."""
        if any(r is None for r in returns):
            return None
        return self.teacher.respond(kind, [float(r) for r in returns if r is not None])


def kind_of(response: Response, asked: FeedbackKind | str) -> FeedbackKind:
    """The kind a response answers (can't tell answers the kind asked)."""
    if isinstance(response, CantTell):
        return FeedbackKind(asked)
    return FeedbackKind(RESPONSE_KIND[type(response)])


def source_of(traj: Trajectory, default: EpisodeSource) -> EpisodeSource:
    """An imported episode keeps the source it was exported with."""
    try:
        return EpisodeSource(traj.meta.get("source", default.value))
    except ValueError:
        return default


def episode_info(index: int, traj: Trajectory, source: EpisodeSource, source_id: int, **extra: Any) -> EpisodeInfo:
    return EpisodeInfo(index=index, source=source, source_id=source_id, length=len(traj), success=traj.success,
                       true_return=traj.true_return, **extra)  # fmt: skip


class RunFolderData:
    """The teaching dataset of a run folder: the learner's trajectories and demonstrations as its
    checkpoint holds them, and the responses it took (a CLI run's teacher is simulated)."""

    def __init__(self, run_dir: Path, licence: str = "unknown") -> None:
        from backend.compose import config_of_run
        from backend.learner.checkpoint import load_checkpoint
        from backend.learner.config import to_dict

        self.cfg = config_of_run(run_dir)
        state = load_checkpoint(run_dir)["trainer"]
        self._store: list[Trajectory] = list(state["store"]["trajectories"])
        self._demos: list[Trajectory] = list(state["demos"]["trajectories"])
        answers = state.get("prefs", {}).get("answers", [])
        self.run = run_dir.resolve().name
        self._info = dataset_info(self.cfg, f"run folder {run_dir}", self.run, to_dict(self.cfg), licence)
        demo_default = EpisodeSource.SCRIPTED_EXPERT if self.cfg.demo_file is None else EpisodeSource.UPLOADED
        self._rows: list[tuple[EpisodeInfo, Trajectory]] = []
        for i, t in enumerate(self._store):
            info = episode_info(len(self._rows), t, source_of(t, EpisodeSource.LEARNER), i, seed=self.cfg.seed)
            self._rows.append((info, t))
        for i, t in enumerate(self._demos):
            info = episode_info(len(self._rows), t, source_of(t, demo_default), i, seed=None, used=True)
            self._rows.append((info, t))
        judge = OracleJudge()
        teacher = f"simulated-{self.cfg.teacher}"
        self._queries = []
        for qid, ids, value, rnd in answers:
            ids = tuple(int(i) for i in ids)
            response = response_from_json(value)
            kind = kind_of(response, self.cfg.feedback.kind)
            self._queries.append(
                AnsweredQuery(
                    query_id=int(qid),
                    run=self.run,
                    episodes=ids,
                    kind=kind,
                    response=response,
                    teacher=teacher,
                    round=int(rnd),
                    oracle=judge(kind, [self._store[i].true_return for i in ids]),
                )
            )

    @property
    def info(self) -> DatasetInfo:
        return self._info

    def episode_infos(self) -> list[EpisodeInfo]:
        return [info for info, _ in self._rows]

    def episodes(self) -> Iterator[Episode]:
        for info, traj in self._rows:
            yield Episode(info, traj)

    def queries(self) -> list[AnsweredQuery]:
        return list(self._queries)

    def clip_of(self, index: int) -> str | None:
        return None
