"""
The policy of Deep TAMER and DQN-TAMER: SB3's :class:`~stable_baselines3.dqn.policies.DQNPolicy` (``q_net`` and
``q_net_target``, the Q-function of the environment's reward) plus ``h_net``, the model ``H(s, a)`` of the
teacher's feedback (the same architecture, one output per action, its own optimizer ``h_optimizer``). It acts
greedily on ``alpha_q * Q(s, a) + alpha_h * H(s, a)``; the two weights are a buffer of the module, so they are
saved with the policy's parameters.

Two options beyond the paper (defaults off, the paper's rule):

- ``h_standardize_inputs``: ``H`` sees observations standardized by their running mean and variance over every
  state collected (kept as buffers of the module, saved with it); ``Q`` sees them as they are.
- ``h_scale="q"``: ``H``'s term is scaled, per state, to ``Q``'s spread over the actions there,
  ``max((max_a Q - min_a Q) / 2, 1)``: ``H``'s range of [-1, 1] then spans ``Q``'s, so ``H`` can still move the
  argmax once ``Q``'s values are tens (a flat, untrained ``Q`` leaves the paper's rule).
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
    :param h_standardize_inputs: standardize ``H``'s inputs (see the module docstring); Box observations only
    :param h_scale: ``None`` (the paper's rule) or ``"q"``: ``H``'s term on ``Q``'s scale (see the module docstring)
    :param kwargs: the arguments of :class:`DQNPolicy`
    """

    h_net: QNetwork
    alphas: th.Tensor
    h_obs_mean: th.Tensor
    h_obs_var: th.Tensor
    h_obs_count: th.Tensor

    def __init__(
        self,
        *args: Any,
        alpha_q: float = 1.0,
        alpha_h: float = 1.0,
        h_learning_rate: float = 1e-4,
        h_standardize_inputs: bool = False,
        h_scale: str | None = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(h_standardize_inputs, bool):
            raise ValueError(f"h_standardize_inputs must be True or False, got {h_standardize_inputs!r}.")
        if h_scale not in (None, "q"):
            raise ValueError(f"h_scale must be None (the paper's action rule) or 'q' (H on Q's scale), got {h_scale!r}.")
        self.h_standardize_inputs = h_standardize_inputs
        self.h_scale = h_scale
        self._initial_alphas = (validate_alpha("alpha_q", alpha_q), validate_alpha("alpha_h", alpha_h))
        if self._initial_alphas == (0.0, 0.0):
            raise ValueError("alpha_q and alpha_h are both 0: the action rule alpha_q * Q + alpha_h * H would be empty.")
        h_learning_rate = float(h_learning_rate)
        if not (math.isfinite(h_learning_rate) and h_learning_rate > 0.0):
            raise ValueError(f"h_learning_rate must be a positive number, got {h_learning_rate!r}.")
        self.h_learning_rate = h_learning_rate
        super().__init__(*args, **kwargs)
        if h_standardize_inputs and len(self.observation_space.shape or ()) != 1:
            raise ValueError(
                f"h_standardize_inputs needs flat Box observations, got {self.observation_space}: standardize them "
                "with VecNormalize instead (the zoo's normalize: true)."
            )

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        self.h_net = self.make_q_net()
        self.h_optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.h_net.parameters(), lr=self.h_learning_rate, **self.optimizer_kwargs
        )
        self.register_buffer("alphas", th.tensor(self._initial_alphas, dtype=th.float32))
        shape = self.observation_space.shape or ()
        size = int(shape[0]) if len(shape) == 1 else 0
        self.register_buffer("h_obs_mean", th.zeros(size))
        self.register_buffer("h_obs_var", th.ones(size))
        self.register_buffer("h_obs_count", th.zeros(()))

    def h_values(self, obs: PyTorchObs) -> th.Tensor:
        """``H(s, .)`` (on standardized inputs with ``h_standardize_inputs``), shape (batch, n_actions)."""
        if self.h_standardize_inputs and float(self.h_obs_count) > 0:
            obs = ((obs - self.h_obs_mean) / th.sqrt(self.h_obs_var + 1e-8)).clamp(-10.0, 10.0)  # type: ignore[operator]
        return self.h_net(obs)

    def update_h_input_stats(self, obs: th.Tensor) -> None:
        """Add a batch of (preprocessed) observations to ``H``'s running input mean and variance (Chan et al.)."""
        batch = obs.reshape(-1, self.h_obs_mean.shape[0]).to(self.h_obs_mean.dtype)
        n, count = float(batch.shape[0]), float(self.h_obs_count)
        mean, var = batch.mean(dim=0), batch.var(dim=0, unbiased=False)
        delta, total = mean - self.h_obs_mean, count + n
        m2 = self.h_obs_var * count + var * n + delta**2 * count * n / total
        self.h_obs_mean += delta * n / total
        self.h_obs_var.copy_(m2 / total)
        self.h_obs_count.fill_(total)

    def scores(self, obs: PyTorchObs) -> th.Tensor:
        """``alpha_q * Q(s, .) + alpha_h * H(s, .)`` (with ``h_scale="q"``, H's term times Q's spread there), shape
        (batch, n_actions); a term whose weight is 0 is not computed."""
        alpha_q, alpha_h = float(self.alphas[0]), float(self.alphas[1])
        q_values = self.q_net(obs) if alpha_q > 0.0 or (alpha_h > 0.0 and self.h_scale == "q") else None
        total: th.Tensor | None = None
        if alpha_h > 0.0:
            h_term = alpha_h * self.h_values(obs)
            if self.h_scale == "q":
                assert q_values is not None
                spread = (q_values.max(dim=1, keepdim=True).values - q_values.min(dim=1, keepdim=True).values) / 2
                h_term = h_term * spread.clamp_min(1.0)
            total = h_term
        if alpha_q > 0.0:
            assert q_values is not None
            q_term = alpha_q * q_values
            total = q_term if total is None else total + q_term
        if total is None:  # alpha_h decayed to exactly 0 with alpha_q = 0: H still ranks the actions
            total = self.h_values(obs)
        return total

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.scores(obs).argmax(dim=1).reshape(-1)

    def set_training_mode(self, mode: bool) -> None:
        super().set_training_mode(mode)
        self.h_net.set_training_mode(mode)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            alpha_q=self._initial_alphas[0],
            alpha_h=self._initial_alphas[1],
            h_learning_rate=self.h_learning_rate,
            h_standardize_inputs=self.h_standardize_inputs,
            h_scale=self.h_scale,
        )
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
