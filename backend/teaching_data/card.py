"""The card of an hf export: ``dataset.json`` for programs (this layout's version, the task, the
spaces, the counts, the run's settings) and ``README.md`` for people and the Hugging Face Hub
(its YAML ``configs`` name the three tables)."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Any

from backend.teaching_data.records import DATASET_VERSION, DatasetInfo

FORMAT = "ailp-teach/hf"
TABLES = ("episodes", "steps", "queries")


def dataset_card(info: DatasetInfo, counts: dict[str, Any]) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": DATASET_VERSION,
        "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "task": info.task,
        "env_id": info.env_id,
        "method": info.method,
        "name": info.name,
        "source": info.source,
        "licence": info.licence,
        "observation_space": {"shape": [info.obs_dim], "dtype": "float32"},
        "action_space": {
            "shape": [info.act_dim],
            "dtype": "float32",
            "low": -1.0,
            "high": 1.0,
            "native_low": list(info.action_low),
            "native_high": list(info.action_high),
        },
        "counts": counts,
        "config": info.config,
    }


def readme(card: dict[str, Any]) -> str:
    counts = card["counts"]
    configs = "\n".join(f"- config_name: {t}\n  data_files:\n  - split: train\n    path: {t}/*.parquet" for t in TABLES)
    sources = ", ".join(f"{n} {s}" for s, n in sorted(counts["episodes_by_source"].items())) or "none"
    kinds = ", ".join(f"{n} {k}" for k, n in sorted(counts["responses_by_kind"].items())) or "none"
    settings = "\n".join(f"    {line}" for line in json.dumps(card["config"], indent=2, sort_keys=True).splitlines())
    return f"""---
license: {card["licence"]}
task_categories:
- reinforcement-learning
- robotics
tags:
- ailp-teach
- preference-learning
- imitation-learning
- {card["task"]}
configs:
{configs}
---

# {card["name"]}: {card["task"]} taught with {card["method"]}

A teaching dataset exported by AILP Teach ({card["source"]}, {card["created_at"]}): the robot's
episodes, every step of them, and the teachers' answers to its queries.

- **Task:** `{card["task"]}` (environment `{card["env_id"]}`); observations of
  {card["observation_space"]["shape"][0]} floats, actions of {card["action_space"]["shape"][0]} floats in [-1, 1].
- **Method:** `{card["method"]}`.
- **Counts:** {counts["episodes"]} episodes ({sources}), {counts["steps"]} steps,
  {counts["queries"]} answered queries ({kinds}).
- **Licence:** {card["licence"]}.

## Tables

- `episodes`: one row per episode: `episode_index`, `source` (learner, evaluation,
  scripted-expert, uploaded, teleoperated), `task`, `seed`, `context` (the object and goal
  layout at reset), `length`, `success`, `true_return`, `teacher` (of a demonstration, a
  pseudonym), the state after the last step (`final_qpos`, `final_qvel`).
- `steps`: one row per step: `episode_index`, `step`, `observation`, `next_observation`,
  `action`, `reward`, `success`, `terminated`, `truncated`, `qpos`, `qvel` (MuJoCo state before
  the action).
- `queries`: one row per answered query: `query_id`, `run`, `round`, `teacher` (a pseudonym,
  never a token), `created_at`, `answered_at`, `kind`, `episode_indices` (the clips in the order
  shown, left to right), `response_kind` and `response` (JSON: `{{"kind": "preference",
  "choice": "first"}}`, `{{"kind": "ranking", "order": [[2], [0, 1]]}}` best tier first,
  `{{"kind": "rating", "scores": [5, 1]}}` on a 1-5 scale, or `{{"kind": "cant_tell"}}`),
  `response_time_ms`, `used` (the learner took it), `oracle_response` (what a noiseless teacher
  reading the true return would have answered), `gold` (a gold query: it measured the teacher,
  and `ailp train --init-from` does not train on it).

```python
from datasets import load_dataset
steps = load_dataset("parquet", data_dir="steps")["train"]
queries = load_dataset(".", "queries")["train"]
```

## Settings of the run

```json
{settings}
```
"""
