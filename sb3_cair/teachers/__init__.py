"""
Teachers: Gymnasium wrappers that write binary feedback into ``info["feedback"]`` (+1 good, -1 bad, 0 silent).
See :mod:`sb3_cair.common.feedback` for the layout CAIR reads.
"""

from sb3_cair.teachers.base import CallableTeacher, Teacher
from sb3_cair.teachers.heuristic import PendulumTeacher

__all__ = ["CallableTeacher", "PendulumTeacher", "Teacher"]
