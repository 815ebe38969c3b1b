"""A teaching dataset as what a new run starts from (``RunConfig.init_from``): checked against
the run's task whole, before the learner takes any of it."""

from __future__ import annotations

from backend.learner.imported import ImportedAnswer, ImportedFeedback
from backend.teaching_data.hf import DatasetError
from backend.teaching_data.records import TeachingData


def check_task(data_task: str, obs_dim: int, act_dim: int, task: str, task_obs: int, task_act: int) -> None:
    if data_task != task:
        raise DatasetError(f"the dataset teaches {data_task}, this run's task is {task}")
    if (obs_dim, act_dim) != (task_obs, task_act):
        raise DatasetError(f"the dataset has {obs_dim} observations and {act_dim} actions; "
                           f"{task} has {task_obs} and {task_act}")  # fmt: skip


def imported_feedback(data: TeachingData, task: str, obs_dim: int, act_dim: int) -> ImportedFeedback:
    """Its demonstrations, and its answered queries (gold ones aside) with the episodes they judge."""
    info = data.info
    check_task(info.task, info.obs_dim, info.act_dim, task, obs_dim, act_dim)
    episodes = {e.info.index: e for e in data.episodes()}
    demos = tuple(e.trajectory for e in episodes.values() if e.info.source.is_demonstration)
    judged: dict[int, int] = {}
    answers = []
    for q in data.queries():
        if q.gold:  # it measured a teacher: not something to train on (feedback.gold_trains)
            continue
        for i in q.episodes:
            if i not in episodes:
                raise DatasetError(f"queries.episode_indices: query {q.query_id} names episode {i}, which is missing")
            judged.setdefault(i, len(judged))
        answers.append(ImportedAnswer(tuple(judged[i] for i in q.episodes), q.response, q.round))
    trajectories = tuple(episodes[i].trajectory for i in judged)
    return ImportedFeedback(info.source, demos, trajectories, tuple(answers))
