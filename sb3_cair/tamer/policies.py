"""
The policy of Deep TAMER and DQN-TAMER: SB3's :class:`~stable_baselines3.dqn.policies.DQNPolicy` (``q_net`` and
``q_net_target``, the Q-function of the environment's reward) plus ``h_net``, the model ``H(s, a)`` of the
teacher's feedback (the same architecture, one output per action, its own optimizer ``h_optimizer``). It acts
greedily on ``alpha_q * Q(s, a) + alpha_h * H(s, a)``; the two weights are a buffer of the module, so they are
saved with the policy's parameters.
"""

from __future__ import annotations

import math
from typing import Any

import torch as th
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork


def validate_alpha(name: str, value: Any) -> float:
    """A weight of the action rule: a finite number >= 0."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if isinstance(value, bool) or not (math.isfinite(number) and number >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0 (the weight of its term in the action rule), got {value!r}.")
    return number


class TAMERPolicy(DQNPolicy):
    """
    :class:`DQNPolicy` with the feedback model ``h_net`` (see the module docstring).

    :param alpha_q: the weight of ``Q`` in the action rule (0: act on ``H`` alone, as Deep TAMER)
    :param alpha_h: the weight of ``H`` at the start (the algorithm may decay it)
    :param h_learning_rate: the learning rate of ``h_net``'s optimizer
    :param kwargs: the arguments of :class:`DQNPolicy`
    """

    h_net: QNetwork
    alphas: th.Tensor

    def __init__(
        self, *args: Any, alpha_q: float = 1.0, alpha_h: float = 1.0, h_learning_rate: float = 1e-4, **kwargs: Any
    ) -> None:
        self._initial_alphas = (validate_alpha("alpha_q", alpha_q), validate_alpha("alpha_h", alpha_h))
        if self._initial_alphas == (0.0, 0.0):
            raise ValueError("alpha_q and alpha_h are both 0: the action rule alpha_q * Q + alpha_h * H would be empty.")
        h_learning_rate = float(h_learning_rate)
        if not (math.isfinite(h_learning_rate) and h_learning_rate > 0.0):
            raise ValueError(f"h_learning_rate must be a positive number, got {h_learning_rate!r}.")
        self.h_learning_rate = h_learning_rate
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        self.h_net = self.make_q_net()
        self.h_optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.h_net.parameters(), lr=self.h_learning_rate, **self.optimizer_kwargs
        )
        self.register_buffer("alphas", th.tensor(self._initial_alphas, dtype=th.float32))

    def scores(self, obs: PyTorchObs) -> th.Tensor:
        """``alpha_q * Q(s, .) + alpha_h * H(s, .)``, shape (batch, n_actions); a term whose weight is 0 is not computed."""
        alpha_q, alpha_h = float(self.alphas[0]), float(self.alphas[1])
        total: th.Tensor | None = None
        if alpha_h > 0.0:
            total = alpha_h * self.h_net(obs)
        if alpha_q > 0.0:
            q_term = alpha_q * self.q_net(obs)
            total = q_term if total is None else total + q_term
        if total is None:  # alpha_h decayed to exactly 0 with alpha_q = 0: H still ranks the actions
            total = self.h_net(obs)
        return total

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.scores(obs).argmax(dim=1).reshape(-1)

    def set_training_mode(self, mode: bool) -> None:
        super().set_training_mode(mode)
        self.h_net.set_training_mode(mode)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(alpha_q=self._initial_alphas[0], alpha_h=self._initial_alphas[1], h_learning_rate=self.h_learning_rate)
        return data


MlpPolicy = TAMERPolicy


class CnnPolicy(TAMERPolicy):
    """:class:`TAMERPolicy` for image observations (SB3's NatureCNN features)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(*args, **kwargs)


class MultiInputPolicy(TAMERPolicy):
    """:class:`TAMERPolicy` for dict observations (SB3's CombinedExtractor)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(*args, **kwargs)
