"""An hf export uploaded to the service as a zip: checked from its zip directory before anything
is unzipped (size, count, paths), unzipped beside the store, read back whole (``read_hf``), and
only then given its id. A file that fails any check leaves nothing behind."""

from __future__ import annotations

import secrets
import shutil
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

from backend.teaching_data.hf import CARD_NAME, DatasetError, read_hf

MAX_FILES = 64
"""An export holds a handful of files (the card, three tables); more is not one."""
DATASET_ID_PATTERN = r"^[0-9a-f]{16}$"


def _members(z: zipfile.ZipFile, max_bytes: int) -> tuple[list[zipfile.ZipInfo], str]:
    """The files to unzip and the folder they share (the service's own exports hold one)."""
    files = [i for i in z.infolist() if not i.is_dir()]
    if not files or len(files) > MAX_FILES:
        raise DatasetError(f"file: an export holds a few files, this zip holds {len(files)}")
    if sum(i.file_size for i in files) > max_bytes:
        raise DatasetError(f"file: unzipped it would exceed the limit of {max_bytes} bytes")
    for i in files:
        p = PurePosixPath(i.filename)
        if p.is_absolute() or ".." in p.parts or "\\" in i.filename:
            raise DatasetError(f"file: holds a path outside its folder: {i.filename!r}")
    cards = [PurePosixPath(i.filename) for i in files if PurePosixPath(i.filename).name == CARD_NAME]
    if len(cards) != 1 or len(cards[0].parts) > 2:
        raise DatasetError(f"file: not an hf export (its {CARD_NAME} must be at the top, or in one folder)")
    return files, str(cards[0].parent) if len(cards[0].parts) == 2 else ""


def store_upload(archive: Path, datasets_dir: Path, max_bytes: int) -> tuple[str, dict[str, Any]]:
    """Returns the new dataset's id and its card."""
    datasets_dir.mkdir(parents=True, exist_ok=True)
    tmp = datasets_dir / f".upload-{secrets.token_hex(6)}"
    try:
        try:
            with zipfile.ZipFile(archive) as z:
                files, top = _members(z, max_bytes)
                for info in files:
                    inner = PurePosixPath(info.filename).relative_to(top) if top else PurePosixPath(info.filename)
                    target = tmp / inner
                    target.parent.mkdir(parents=True, exist_ok=True)
                    with z.open(info) as src, target.open("wb") as dst:
                        shutil.copyfileobj(src, dst, 1 << 20)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
            raise DatasetError(f"file: not a readable zip ({exc})") from None
        except ValueError as exc:  # a member outside ``top``
            raise DatasetError(f"file: {exc}") from None
        card = read_hf(tmp).card
        dataset_id = secrets.token_hex(8)
        tmp.replace(datasets_dir / dataset_id)
        return dataset_id, card
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
