"""Trajectory -> H.264 MP4 (yuv420p, +faststart) that every browser plays and can seek."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from backend.learner.trajectory import Trajectory
from backend.render.frames import FrameRenderer


@dataclass(frozen=True)
class ClipSettings:
    width: int = 320
    """Frame width in pixels (even)."""
    height: int = 240
    """Frame height in pixels (even)."""
    stride: int = 2
    """Render every n-th state."""
    fps: int = 40
    """Playback frame rate."""


class EncodeError(RuntimeError):
    pass


def render_clip(renderer: FrameRenderer, traj: Trajectory, out: Path, settings: ClipSettings) -> int:
    """Render and encode ``traj`` to ``out`` (atomically); returns the number of frames."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise EncodeError("ffmpeg is not installed (scripts/setup.sh installs it)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp.mp4")
    cmd = [
        ffmpeg, "-hide_banner", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{renderer.width}x{renderer.height}",
        "-r", str(settings.fps), "-i", "-",
        "-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p",
        "-movflags", "+faststart", str(tmp),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    n = 0
    try:
        for frame in renderer.frames(traj, settings.stride):
            proc.stdin.write(frame.tobytes())
            n += 1
    except BaseException:
        proc.kill()
        proc.wait()
        tmp.unlink(missing_ok=True)
        raise
    _, err = proc.communicate()
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise EncodeError(f"ffmpeg failed: {err.decode(errors='replace').strip()}")
    tmp.replace(out)
    return n
