"""The artifact store: trajectory arrays, clips and checkpoints as files under one root.

Rows store paths relative to the root, so the root can move (a Docker volume, say).
"""

from __future__ import annotations

from pathlib import Path


class ArtifactStore:
    def __init__(self, root: Path) -> None:
        self.root = root.resolve()
        self.root.mkdir(parents=True, exist_ok=True)

    def path(self, relative: str) -> Path:
        p = (self.root / relative).resolve()
        if self.root not in p.parents and p != self.root:
            raise ValueError(f"artifact path escapes the store: {relative}")
        return p

    def run_dir(self, run_id: int) -> Path:
        return self.root / "runs" / str(run_id)

    def datasets_dir(self) -> Path:
        """Uploaded teaching datasets (hf exports), one folder each, named by its id."""
        return self.root / "datasets"

    @staticmethod
    def trajectory_key(run_id: int, trajectory_id: int) -> str:
        return f"runs/{run_id}/trajectories/{trajectory_id}.npz"

    @staticmethod
    def clip_key(run_id: int, trajectory_id: int) -> str:
        return f"runs/{run_id}/clips/{trajectory_id}.mp4"

    @staticmethod
    def demonstration_key(run_id: int, demo_id: int) -> str:
        return f"runs/{run_id}/demonstrations/{demo_id}.npz"
