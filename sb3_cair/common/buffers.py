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

import warnings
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
class FeedbackLearnerBuffers:
    """
    What ``save_replay_buffer`` of a feedback learner (:class:`~sb3_cair.common.collect.FeedbackCollector`: CAIR,
    DQN-TAMER, Deep TAMER) writes: the reward learner's buffer, the feedback buffer and the recent transitions that
    delayed feedback may still be credited to, so a resumed run loses nothing. Files written before 0.2 hold a
    ``CAIRReplayBuffers`` with the feedback buffer as ``teach``: they load as this class.

    :param env: the reward learner's buffer (every transition, environment reward)
    :param feedback: the feedback buffer (transitions that received feedback): CAIR's Teach buffer, DQN-TAMER's H buffer
    :param recent: per environment, the most recent transitions (oldest first)
    :param algo: the class that wrote the file (``None`` in files written before it was recorded)
    :param feedback_buffer_name: the writer's attribute for the feedback buffer (``"teach_buffer"``, ``"h_buffer"``)
    """

    env: ReplayBuffer
    feedback: ReplayBuffer
    recent: list[list[Any]] = field(default_factory=list)
    format_version: int = 1
    algo: str | None = None
    feedback_buffer_name: str | None = None

    def __setstate__(self, state: dict[str, Any]) -> None:
        if "teach" in state:  # (a file written before 0.2)
            state["feedback"] = state.pop("teach")
        self.__dict__.update(state)

    @property
    def teach(self) -> ReplayBuffer:
        """Deprecated name of :attr:`feedback` (it holds DQN-TAMER's H buffer too); goes in the next release."""
        warnings.warn("FeedbackLearnerBuffers.teach is renamed feedback.", DeprecationWarning, stacklevel=2)
        return self.feedback


#: The name files written before 0.2 pickled the class under (they load through it); goes in a later release.
CAIRReplayBuffers = FeedbackLearnerBuffers
