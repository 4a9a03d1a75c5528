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

import contextlib
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3 import HerReplayBuffer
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


#: The arrays of SB3's replay buffers, one row per step (a DictReplayBuffer's observations are dicts of them).
BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _compactable(buffer: Any) -> bool:
    """Whether a buffer's rows beyond its position are unused: a plain or Dict replay buffer, not full, that keeps
    its next observations apart (with ``optimize_memory_usage`` the last one sits in the next row; HER indexes whole
    episodes)."""
    return (isinstance(buffer, ReplayBuffer) and not isinstance(buffer, HerReplayBuffer) and not buffer.full
            and not getattr(buffer, "optimize_memory_usage", False))  # fmt: skip


@contextlib.contextmanager
def filled_rows_only(*buffers: Any) -> Iterator[None]:
    """
    Within this context each buffer that is not full holds only its filled rows, so that pickling it writes those:
    a buffer of 1,000,000 steps that holds 600 writes 600 rows, not 1,000,000 (673 MB for CAIR's pair on Robot Push
    Multi). :func:`full_capacity` gives a loaded one its capacity back. Full buffers, HER buffers and buffers with
    ``optimize_memory_usage`` are left as they are.
    """
    kept: list[tuple[Any, dict[str, Any]]] = []
    try:
        for buffer in buffers:
            if not _compactable(buffer):
                continue
            arrays = {name: getattr(buffer, name) for name in BUFFER_ARRAYS if getattr(buffer, name, None) is not None}
            kept.append((buffer, arrays))
            for name, array in arrays.items():
                rows = buffer.pos
                setattr(buffer, name, {k: v[:rows] for k, v in array.items()} if isinstance(array, dict) else array[:rows])
        yield
    finally:
        for buffer, arrays in kept:
            for name, array in arrays.items():
                setattr(buffer, name, array)


def full_capacity(buffer: Any) -> None:
    """A buffer saved with its filled rows only (:func:`filled_rows_only`), grown back to its ``buffer_size`` rows:
    those beyond its position zeros, as in a new buffer. Buffers already at full size are left as they are."""
    if not isinstance(buffer, ReplayBuffer) or isinstance(buffer, HerReplayBuffer):
        return

    def grown(array: np.ndarray) -> np.ndarray:
        if array.shape[0] == buffer.buffer_size:
            return array
        out = np.zeros((buffer.buffer_size, *array.shape[1:]), dtype=array.dtype)
        out[: array.shape[0]] = array
        return out

    for name in BUFFER_ARRAYS:
        array = getattr(buffer, name, None)
        if array is not None:
            setattr(buffer, name, {k: grown(v) for k, v in array.items()} if isinstance(array, dict) else grown(array))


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
