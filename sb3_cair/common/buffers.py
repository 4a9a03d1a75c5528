"""
Replay buffers for the Teach learner.

The Teach learner is trained by SAC's own update on transitions whose reward is the teacher's feedback
(+1 / -1). Only transitions that received feedback are stored. The buffers below are SB3's
:class:`~stable_baselines3.common.buffers.ReplayBuffer` and
:class:`~stable_baselines3.common.buffers.DictReplayBuffer` with one change: the reward (the feedback)
is never normalized by a ``VecNormalize`` wrapper, whose reward statistics describe the environment's
reward, not the teacher's. Observations are still normalized as for the Env learner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize


class FeedbackReplayBuffer(ReplayBuffer):
    """A :class:`ReplayBuffer` whose rewards are teacher feedback: never reward-normalized."""

    @staticmethod
    def _normalize_reward(reward: np.ndarray, env: VecNormalize | None = None) -> np.ndarray:
        return reward


class DictFeedbackReplayBuffer(DictReplayBuffer):
    """A :class:`DictReplayBuffer` whose rewards are teacher feedback: never reward-normalized."""

    @staticmethod
    def _normalize_reward(reward: np.ndarray, env: VecNormalize | None = None) -> np.ndarray:
        return reward


@dataclass
class CAIRReplayBuffers:
    """
    What ``save_replay_buffer`` of a feedback learner (:class:`~sb3_cair.common.collect.FeedbackCollector`: CAIR,
    DQN-TAMER, Deep TAMER) writes: the reward learner's buffer, the feedback buffer and the recent transitions that
    delayed feedback may still be credited to, so a resumed run loses nothing. (The name and the ``teach`` field
    are CAIR's, kept so that older files load.)

    :param env: the reward learner's buffer (every transition, environment reward)
    :param teach: the feedback buffer (transitions that received feedback): CAIR's Teach buffer, DQN-TAMER's H buffer
    :param recent: per environment, the most recent transitions (oldest first)
    :param algo: the class that wrote the file (``None`` in files written before it was recorded)
    :param feedback_buffer_name: the writer's attribute for the feedback buffer (``"teach_buffer"``, ``"h_buffer"``)
    """

    env: ReplayBuffer
    teach: ReplayBuffer
    recent: list[list[Any]] = field(default_factory=list)
    format_version: int = 1
    algo: str | None = None
    feedback_buffer_name: str | None = None
