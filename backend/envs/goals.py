"""What "better" means for each task, in one sentence a teacher reads above the two clips.
A run's own instructions (set by the admin at creation) replace it."""

from __future__ import annotations

TASK_GOALS: dict[str, str] = {
    "button-press": "Better is pressing the red button in fully: the gripper pushes it straight into its housing.",
    "door-open": "Better is opening the door wide: the gripper pulls the handle so the door swings open.",
    "window-open": "Better is sliding the window open all the way to the left.",
    "door-close": "Better is closing the door fully: it swings shut against its frame.",
    "drawer-close": "Better is pushing the drawer fully closed, flush with its cabinet.",
    "window-close": "Better is sliding the window fully closed to the right.",
    "lever-pull": "Better is pulling the lever all the way up.",
    "point-reach": "Better is the blue dot reaching the green ring sooner and staying inside it.",
    "HalfCheetah-v5": "Better is running forward faster, without flipping over.",
}

GENERIC_GOAL = "Better is the attempt that comes closer to doing the task: more progress, fewer mistakes."
"""For a task without its own sentence (any Gymnasium id)."""


def goal_of(task: str) -> str:
    return TASK_GOALS.get(task, GENERIC_GOAL)
