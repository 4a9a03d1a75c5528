"""
A person as a teacher: the feedback source (thread-safe, time-stamped), the teacher wrapper with the credit rule in
wall time, the teaching page and its server, and session recording and replay. See ``python -m sb3_cair.teach``.
"""

from sb3_cair.human.session import ReplayTeacher, SessionRecorder, add_session_feedback, load_session
from sb3_cair.human.source import FeedbackSource, Press
from sb3_cair.human.teacher import PERSON_WINDOW, HumanTeacher

__all__ = [
    "PERSON_WINDOW",
    "FeedbackSource",
    "HumanTeacher",
    "Press",
    "ReplayTeacher",
    "SessionRecorder",
    "add_session_feedback",
    "load_session",
]
