"""A service run as a teaching dataset: the rows ``storage/feedback.py: teaching_rows`` reads
and the arrays of the artifact store, loaded one episode at a time."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

from sqlalchemy.orm import Session

from backend.learner.config import RunConfig
from backend.learner.feedback import response_from_json
from backend.learner.trajectory import Trajectory, load_trajectories
from backend.teaching_data.hf import DatasetError
from backend.teaching_data.records import AnsweredQuery, DatasetInfo, Episode, EpisodeInfo, EpisodeSource
from backend.teaching_data.sources import OracleJudge, dataset_info, episode_info, kind_of
from storage.artifacts import ArtifactStore
from storage.feedback import TeachingRows, teaching_rows
from storage.models import ClipStatus, Run, TrajectoryKind


class ServiceRunData:
    """``rows`` are read before (a session need not stay open while the arrays stream);
    ``scripted`` are the run's initial demonstrations of the scripted expert, which no row
    holds (``compose.load_demos`` as the worker reads them)."""

    def __init__(self, cfg: RunConfig, config: dict[str, Any], run_id: int, name: str, rows: TeachingRows,
                 artifacts: ArtifactStore, pseudonym: Callable[[int], str], scripted: list[Trajectory],
                 licence: str = "unknown") -> None:  # fmt: skip
        self.cfg, self.artifacts, self.run = cfg, artifacts, f"run-{run_id}"
        self._info: DatasetInfo = dataset_info(cfg, f"service run {run_id}", name, config, licence)
        self._rows: list[tuple[EpisodeInfo, str | Trajectory, str | None]] = []
        """Each episode's row, its array file (or its trajectory), its clip file."""
        index_of: dict[int, int] = {}
        for t in rows.trajectories:
            source = EpisodeSource.EVALUATION if t.kind is TrajectoryKind.EVALUATION else EpisodeSource.LEARNER
            index_of[t.id] = len(self._rows)
            info = EpisodeInfo(
                index=len(self._rows),
                source=source,
                source_id=t.id,
                length=t.length,
                success=t.success,
                true_return=t.true_return,
                seed=cfg.seed,
                env_steps=t.env_steps,
            )
            clip = artifacts.path(t.clip_path) if t.clip_status is ClipStatus.READY and t.clip_path else None
            self._rows.append((info, t.array_path, None if clip is None else str(clip)))
        for i, traj in enumerate(scripted):
            info = episode_info(len(self._rows), traj, EpisodeSource.SCRIPTED_EXPERT, i, used=True)
            self._rows.append((info, traj, None))
        for d in rows.demonstrations:
            source = EpisodeSource.TELEOPERATED if d.name.startswith("teleop") else EpisodeSource.UPLOADED
            info = EpisodeInfo(index=len(self._rows), source=source, source_id=d.id, length=d.length,
                               success=d.success, true_return=d.true_return, teacher=pseudonym(d.user_id),
                               used=d.used_gen is not None)  # fmt: skip
            self._rows.append((info, d.array_path, None))
        # Plain values now: the rows may be expired once their session commits.
        self._answers = [
            (query.id, query.kind, query.round, query.created_at, label.user_id, dict(label.response),
             label.time_taken_ms, label.used_gen is not None, label.created_at,
             tuple(index_of[item.trajectory_id] for item in query.items), query.gold)
            for label, query in rows.answers
        ]  # fmt: skip
        self._pseudonym = pseudonym

    @property
    def info(self) -> DatasetInfo:
        return self._info

    def episode_infos(self) -> list[EpisodeInfo]:
        return [info for info, _, _ in self._rows]

    def _trajectory(self, held: str | Trajectory) -> Trajectory:
        if isinstance(held, Trajectory):
            return held
        return load_trajectories(self.artifacts.path(held))[0][0]

    def episodes(self) -> Iterator[Episode]:
        for info, held, _ in self._rows:
            yield Episode(info, self._trajectory(held))

    def queries(self) -> list[AnsweredQuery]:
        judge = OracleJudge()
        out = []
        for qid, asked, rnd, created, user_id, value, took_ms, used, answered, ids, gold in self._answers:
            response = response_from_json(value)
            kind = kind_of(response, asked)
            returns = [self._rows[i][0].true_return for i in ids]
            out.append(
                AnsweredQuery(
                    query_id=qid, run=self.run, episodes=ids, kind=kind, response=response,
                    teacher=self._pseudonym(user_id), round=rnd, created_at=created, answered_at=answered,
                    response_time_ms=took_ms, used=used, oracle=judge(kind, returns), gold=gold,
                )
            )  # fmt: skip
        return out

    def clip_of(self, index: int) -> str | None:
        return self._rows[index][2]


def read_service_run(
    session: Session,
    run_id: int,
    artifacts: ArtifactStore,
    pseudonym: Callable[[int], str],
    data_dir: str,
    licence: str = "unknown",
) -> ServiceRunData:
    """A service run's dataset: its rows read now (the session may close after), its arrays as
    they stream. ``data_dir`` is where this machine caches the scripted expert's demonstrations."""
    from dataclasses import replace

    from backend.compose import load_demos
    from backend.learner.config import from_dict, to_dict

    run = session.get(Run, run_id)
    if run is None:
        raise DatasetError(f"run {run_id} does not exist")
    cfg = replace(from_dict(RunConfig, run.config), data_dir=data_dir)
    scripted = load_demos(cfg)[0] if cfg.demo_file is None else []
    return ServiceRunData(cfg, to_dict(cfg) | {"data_dir": None}, run_id, run.name, teaching_rows(session, run_id),
                          artifacts, pseudonym, scripted, licence)  # fmt: skip
