"""Checkpoints: everything needed to resume a run exactly, written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

CHECKPOINT_NAME = "checkpoint.pt"
FORMAT_VERSION = 1


def save_checkpoint(run_dir: Path, config: dict[str, Any], trainer_state: dict[str, Any]) -> Path:
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / CHECKPOINT_NAME
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"version": FORMAT_VERSION, "config": config, "trainer": trainer_state}, tmp)
    # rename is atomic: a crash leaves the previous checkpoint intact.
    tmp.replace(path)
    return path


def load_checkpoint(run_dir: Path) -> dict[str, Any]:
    path = run_dir / CHECKPOINT_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {CHECKPOINT_NAME}")
    state = torch.load(path, weights_only=False)
    if state.get("version") != FORMAT_VERSION:
        raise ValueError(f"{path}: checkpoint format {state.get('version')} is not {FORMAT_VERSION}")
    return dict(state)
