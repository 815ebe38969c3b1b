"""The export formats (one definition: ``ailp export --format``, the API's ``format`` and the
run page's buttons read it) and the one call that writes a dataset in any of them."""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Any

from backend.teaching_data.records import TeachingData


class ExportFormat(enum.StrEnum):
    HF = "hf"
    """The teaching dataset as parquet tables (episodes, steps, queries) with a dataset card:
    what ``datasets.load_dataset`` and the Hugging Face Hub read, and ``--init-from`` takes."""
    MINARI = "minari"
    """The episodes as a Minari dataset (hdf5), the queries as a parquet table beside it."""
    LEROBOT = "lerobot"
    """The LeRobot dataset v3.0 layout (meta/, data/, videos/ of the rendered clips)."""
    POLICY = "policy"
    """The trained actor alone, as TorchScript: ``torch.jit.load(path)(obs)`` gives the action."""

    @property
    def is_dataset(self) -> bool:
        return self is not ExportFormat.POLICY


def write_dataset(data: TeachingData, fmt: ExportFormat, out: Path, videos: bool = False) -> dict[str, Any]:
    """Writes ``data`` into the folder ``out``; returns what was written (counts, ids).
    ``videos``: lerobot only, every episode rendered (minutes for a long run: the CLI's choice)."""
    if fmt is ExportFormat.HF:
        from backend.teaching_data.hf import write_hf

        card = write_hf(data, out)
        return {"format": fmt.value, "path": str(out), **card["counts"]}
    if fmt is ExportFormat.MINARI:
        from backend.teaching_data.minari_export import write_minari

        return {"format": fmt.value, "path": str(out), **write_minari(data, out)}
    if fmt is ExportFormat.LEROBOT:
        from backend.teaching_data.lerobot import write_lerobot

        return {"format": fmt.value, "path": str(out), **write_lerobot(data, out, videos)}
    raise ValueError(f"format: {fmt.value} is not a dataset format")


def choose_gl_for_videos() -> None:
    """MuJoCo reads its GL backend at import: choose it before anything imports mujoco."""
    import os
    import sys

    if "mujoco" in sys.modules:
        if not os.environ.get("MUJOCO_GL"):
            raise RuntimeError("videos: mujoco was imported before a GL backend was chosen")
        return
    from backend.render.gl import choose_gl_backend

    choose_gl_backend(os.environ.get("MUJOCO_GL", "auto") or "auto")
