"""
How CAIR's Env learner learns from data the blend chose (beyond the paper). Env is a SAC learner on the environment's
reward, but the transitions it learns from were acted by the blend, mostly by Teach's mean: a passive learner in
the sense of tandem RL (Ostrovski, Castro and Dabney, NeurIPS 2021), whose critic over-rates the actions its own actor
prefers and never takes. Two pieces here, one an option of :class:`~sb3_cair.cair.CAIR`, one of the experimental
class (the third, LayerNorm in the critics, is the policy's ``critic_layer_norm``; see :mod:`sb3_cair.common.critics`):

- :class:`TeachProposalTarget` (:class:`~sb3_cair.experimental.HandoverCAIR`'s ``teach_proposal_target=True``: it
  lost on reading B, Env's critic leaving its range): Env's TD target bootstraps from the better, under
  Env's target critic, of Env's and Teach's actions at the next state, as IBRL (Hu, Mirchandani and Sadigh, RSS 2024)
  does with its imitation policy: ``r + gamma (1 - d) (max(minQ'(s', a_env'), minQ'(s', a_teach')) - alpha log
  pi_env(a_env' | s'))``. Env's critic then learns the value of following Teach where Teach is better, so Env's
  actor can only overtake Teach where it finds better;
- :class:`EnvEpisodes` (``env_episode_share=p``): a share ``p`` of the training episodes, drawn at each episode's
  start, is acted by Env's actor alone (SAC's own sampling), so that its critic sees what its own actions lead to,
  as Jump-Start RL's learner does after its guide's horizon (Uchendu et al., ICML 2023). The teacher still speaks
  on those steps and Teach still learns from them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn


class TeachProposalTarget(nn.Module):
    """
    Env's target critic as IBRL's target reads it, for SAC's own ``train``: called as SAC calls its target critic,
    ``(next_obs, a_env')``, it returns each twin as ``max(minQ'(s', a_env'), minQ'(s', a_teach'))``, with
    ``a_teach'`` Teach's deterministic action, so that SAC's ``min`` over the twins gives IBRL's target. Its
    parameters are the target critic's alone (SAC's Polyak update runs on them unchanged); Teach's actor is held
    outside the module's parameters and not differentiated.

    :param critic_target: Env's target critic
    :param teach_actor: Teach's actor
    """

    def __init__(self, critic_target: ContinuousCritic, teach_actor: nn.Module) -> None:
        super().__init__()
        self.critic_target = critic_target
        self._teach_actor = [teach_actor]  # a list: not a submodule, its parameters are not the target's
        #: the share of next states where Teach's proposal gave the target, in the last call
        self.last_teach_share = float("nan")

    def forward(self, observation: Any, env_action: th.Tensor) -> tuple[th.Tensor, ...]:
        with th.no_grad():
            teach_action = self._teach_actor[0](observation, deterministic=True)
            q_env = th.cat(self.critic_target(observation, env_action), dim=1).min(dim=1, keepdim=True).values
            q_teach = th.cat(self.critic_target(observation, teach_action), dim=1).min(dim=1, keepdim=True).values
            self.last_teach_share = float((q_teach > q_env).float().mean())
            best = th.maximum(q_env, q_teach)
        return tuple(best for _ in range(self.critic_target.n_critics))


class EnvEpisodes:
    """
    Which environments' current episode Env's actor acts alone (``env_episode_share``): at each episode's start, with
    probability ``share``, drawn from a generator of its own (seeded with the model), so that the training's other
    random streams are as without it.

    :param share: the probability that an episode is Env's, in [0, 1]
    :param n_envs: how many environments are collected from
    :param seed: the generator's seed (the model's)
    """

    def __init__(self, share: float, n_envs: int, seed: int | None) -> None:
        self.share = share
        self.rng = np.random.default_rng(seed)
        self.acting = self.rng.random(n_envs) < share
        self.episodes = 0  # episodes started so far
        self.env_episodes = int(self.acting.sum())  # ... and those that Env acted alone

    def mask(self) -> th.Tensor:
        """Per environment, whether Env acts alone there now: a bool tensor of shape (n_envs, 1)."""
        return th.as_tensor(self.acting).reshape(-1, 1)

    def episodes_ended(self, dones: np.ndarray) -> None:
        """Draw who acts each new episode of the environments whose episode just ended."""
        for index in np.flatnonzero(dones):
            self.acting[index] = self.rng.random() < self.share
            self.episodes += 1
            self.env_episodes += int(self.acting[index])


def check_env_learning_options(teach_proposal_target: Any, env_episode_share: Any) -> dict[str, Any]:
    """Check the options of Env's learning (each with what to pass instead); return them by name."""
    if not isinstance(teach_proposal_target, (bool, np.bool_)):
        raise ValueError(
            "teach_proposal_target must be True (Env's TD target bootstraps from the better of Env's and Teach's "
            f"actions, IBRL's) or False (SAC's target, the paper's), got {teach_proposal_target!r}."
        )
    try:
        share = float(env_episode_share)
    except (TypeError, ValueError):
        share = float("nan")
    if isinstance(env_episode_share, bool) or not 0.0 <= share <= 1.0:
        raise ValueError(
            "env_episode_share must be a number in [0, 1]: the share of training episodes Env's actor acts alone "
            f"(0, the paper's: the blend acts in every episode), got {env_episode_share!r}."
        )
    return dict(teach_proposal_target=bool(teach_proposal_target), env_episode_share=share)
