"""Off-screen rendering of stored trajectories into browser-playable clips."""

from backend.render.clips import ClipSettings, render_clip
from backend.render.frames import FrameRenderer, make_frame_renderer

__all__ = ["ClipSettings", "FrameRenderer", "make_frame_renderer", "render_clip"]
