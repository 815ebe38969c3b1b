"""Teachers: sources of preference labels and demonstrations behind ``FeedbackSource``."""

from backend.teachers.simulated import TEACHER_PRESETS, SimulatedTeacher, TeacherParams, make_teacher

__all__ = ["TEACHER_PRESETS", "SimulatedTeacher", "TeacherParams", "make_teacher"]
