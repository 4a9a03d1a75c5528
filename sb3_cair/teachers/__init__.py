"""
Teachers: Gymnasium wrappers that write binary feedback into ``info["feedback"]`` (+1 good, -1 bad, 0 silent),
and modifiers that make a teacher imperfect. See :mod:`sb3_cair.common.feedback` for the layout CAIR reads.

>>> import gymnasium as gym
>>> from sb3_cair.teachers import SeeableTeacher, NoisyFeedback, SparseFeedback
>>> env = SparseFeedback(NoisyFeedback(SeeableTeacher(gym.make("BipedalWalker-v3")), flip_prob=0.1), prob=0.3)
>>> obs, info = env.reset(seed=0)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
>>> info["feedback"] in (-1, 0, 1)
True
"""

from sb3_cair.teachers.base import CallableTeacher, Teacher
from sb3_cair.teachers.heuristic import GoalPushTeacher, PendulumTeacher, PushGoalTeacher, PushTeacher, SeeableTeacher
from sb3_cair.teachers.modifiers import (
    CreditWindow,
    DelayedFeedback,
    FeedbackBudget,
    FeedbackModifier,
    NoisyFeedback,
    SparseFeedback,
    ToggleFeedback,
)
from sb3_cair.teachers.oracle import DiscreteOracleTeacher, OracleTeacher

__all__ = [
    "CallableTeacher",
    "CreditWindow",
    "DelayedFeedback",
    "DiscreteOracleTeacher",
    "FeedbackBudget",
    "FeedbackModifier",
    "GoalPushTeacher",
    "NoisyFeedback",
    "OracleTeacher",
    "PendulumTeacher",
    "PushGoalTeacher",
    "PushTeacher",
    "SeeableTeacher",
    "SparseFeedback",
    "Teacher",
    "ToggleFeedback",
]
