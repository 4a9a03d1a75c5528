"""
A critic whose hidden layers are normalized: SB3's ``ContinuousCritic`` with ``LayerNorm`` after each hidden
``Linear`` (before the activation), as RLPD (Ball, Smith, Kostrikov and Levine, ICML 2023) does for SAC learning from
data another policy collected. LayerNorm bounds how far the critic's values can grow for actions its data do not
cover (its output is a linear map of a vector of norm ``sqrt(width)``), without the pessimism of offline RL's terms.

CAIR takes it through ``policy_kwargs=dict(critic_layer_norm=True)`` (both learners' critics); any SAC policy gets it
from :func:`layer_norm_critic`.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from torch import nn


class LayerNormContinuousCritic(ContinuousCritic):
    """
    :class:`~stable_baselines3.common.policies.ContinuousCritic` (twin Q-networks) whose hidden layers are followed
    by ``LayerNorm``; it takes the same arguments.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, net_arch, features_extractor, features_dim, activation_fn,
                         **kwargs)  # fmt: skip
        action_dim = get_action_dim(self.action_space)
        self.q_networks = []
        for index in range(self.n_critics):
            # SB3's own MLP with LayerNorm after each hidden Linear (before the activation), none after the output
            q_net = nn.Sequential(
                *create_mlp(features_dim + action_dim, 1, list(net_arch), activation_fn, post_linear_modules=[nn.LayerNorm])
            )
            self.add_module(f"qf{index}", q_net)  # in place of ContinuousCritic's plain MLP of that name
            self.q_networks.append(q_net)


def layer_norm_critic(critic_kwargs: dict[str, Any]) -> ContinuousCritic:
    """A :class:`LayerNormContinuousCritic` from the keyword arguments SB3's ``SACPolicy.make_critic`` builds."""
    return LayerNormContinuousCritic(**critic_kwargs)
