"""
The feedback buffer of Deep TAMER and DQN-TAMER: transitions that received feedback, with the feedback as the
reward (never normalized, as :mod:`sb3_cair.common.buffers`) and each one's credit weight, its share of the
feedback it got (1 when the feedback is about that one transition; Deep TAMER's window spreads one feedback
over many, see :mod:`sb3_cair.common.credit`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_cair.common.buffers import DictFeedbackReplayBuffer, FeedbackReplayBuffer


class _Weighted:
    """Adds a weight per stored transition to an SB3 replay buffer (one env: transitions are stored one at a time)."""

    buffer_size: int
    pos: int
    full: bool
    weights: np.ndarray

    def _init_weights(self) -> None:
        self.weights = np.zeros((self.buffer_size,), dtype=np.float32)

    def add_weighted(
        self, obs: Any, next_obs: Any, action: np.ndarray, reward: np.ndarray, done: np.ndarray, infos: list, weight: float
    ) -> int:
        """Store one transition with its weight; returns the index it was stored at."""
        index = self.pos
        self.weights[index] = weight
        self.add(obs, next_obs, action, reward, done, infos)  # type: ignore[attr-defined]
        return index

    def sample_weighted(self, batch_size: int, env: VecNormalize | None = None) -> tuple[Any, th.Tensor]:
        """A uniform batch (with replacement) and its weights."""
        upper = self.buffer_size if self.full else self.pos
        indices = np.random.randint(0, upper, size=batch_size)
        return self.get_weighted(indices, env)

    def get_weighted(self, indices: np.ndarray, env: VecNormalize | None = None) -> tuple[Any, th.Tensor]:
        """The transitions at ``indices`` and their weights."""
        indices = np.asarray(indices, dtype=np.int64)
        samples = self._get_samples(indices, env=env)  # type: ignore[attr-defined]
        return samples, self.to_torch(self.weights[indices])  # type: ignore[attr-defined]


class WeightedFeedbackBuffer(_Weighted, FeedbackReplayBuffer):
    """:class:`~sb3_cair.common.buffers.FeedbackReplayBuffer` with a credit weight per transition."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._init_weights()


class DictWeightedFeedbackBuffer(_Weighted, DictFeedbackReplayBuffer):
    """:class:`~sb3_cair.common.buffers.DictFeedbackReplayBuffer` with a credit weight per transition."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._init_weights()


Samples = ReplayBufferSamples | DictReplayBufferSamples
