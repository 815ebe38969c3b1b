"""Paths a test teacher drives through the teleop handlers (what a person does with the gizmo)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from teacher_ui.session import TeleopSession


def press_button(session: TeleopSession, move: Callable[[Any], Any]) -> None:
    """button-press-v3: line the gripper up in front of the button, then push it in. ``move`` is
    the gizmo's handler (``TeleopApp.on_gizmo`` or ``TeleopSession.move_target``)."""
    move(session.target)  # the first move starts the episode
    while session.running:
        o = session.obs
        hand, button = o[0:3], o[4:7] + np.array([0.0, 0.0, -0.07])
        if abs(hand[0] - button[0]) > 0.02 or abs(hand[2] - button[2]) > 0.02:
            move(np.array([button[0], hand[1], button[2]]))
        else:
            move(button + np.array([0.0, 0.12, 0.0]))
        session.tick()


def reach_goal(session: TeleopSession, move: Callable[[Any], Any]) -> None:
    """point-reach: put the 2-D target on the goal and hold it there."""
    while True:
        move(session.obs[2:4])
        if not session.running and session.steps:
            return
        session.tick()


def button_press_keys(session: TeleopSession) -> str:
    """button-press-v3 by keyboard alone, planned from the layout on screen: line the target up
    with the button (A/D across, Q/E in height), then push it in (W). With the episode waiting
    between moves, each press is carried out in full before the next, so the plan needs no
    feedback however slowly the keys arrive."""
    o, step = session.obs, session.nudge_size
    hand, button = o[0:3], o[4:7] + np.array([0.0, 0.0, -0.07])
    dx, dz = round((button[0] - hand[0]) / step), round((button[2] - hand[2]) / step)
    dy = round((button[1] + 0.12 - hand[1]) / step)
    return ("D" * dx if dx > 0 else "A" * -dx) + ("E" * dz if dz > 0 else "Q" * -dz) + "W" * max(dy, 0)
