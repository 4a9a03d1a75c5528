"""
Options that lost in the benchmarks, kept to reproduce them: :class:`HandoverCAIR` is CAIR with the ways of handing
control back to Env that the hand-over study tried, and the two that the env-learning ablation tried: IBRL's target
for Env and the outcome hand-over (``outcome_window``). The documentation's "What was tried" has each one's result.
None is in a shipped entry; none is CAIR's. In rl-zoo3 it is ``--algo cair_handover`` (the CAIR entries' files
apply: ``-conf cair``).

    >>> from sb3_cair.experimental import HandoverCAIR
    >>> model = HandoverCAIR("MlpPolicy", env, env_bc_coef=0.4, teach_gamma=0.9)  # doctest: +SKIP

    python -m sb3_cair.train --algo cair_handover --env RobotPushMultiReach-v0 -conf cair -params env_bc_coef:0.4
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from sb3_cair.cair.cair import CAIR
from sb3_cair.cair.env_learning import TeachProposalTarget
from sb3_cair.cair.teach_update import train_teach_conservative, train_towards_taken
from sb3_cair.cair.trust_factors import OutcomeHandover

__all__ = ["HandoverCAIR"]


def check_outcome_window(window: Any, env_episode_share: Any) -> int | None:
    """``outcome_window``: None, or a whole number of episodes of at least 2 with Env acting some episodes alone."""
    if window is None:
        return None
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 2:
        raise ValueError(
            "outcome_window must be None (off) or a whole number of at least 2: how many of Env's own training "
            f"episodes each comparison with the blend's takes, got {window!r}."
        )
    if (
        not isinstance(env_episode_share, (int, float, np.number))
        or isinstance(env_episode_share, bool)
        or not (env_episode_share > 0)
    ):
        raise ValueError(
            "outcome_window compares the episodes Env's actor acts alone with the blend's, so it needs "
            f"env_episode_share > 0 (e.g. 0.25), got env_episode_share={env_episode_share!r}."
        )
    return int(window)


class HandoverCAIR(CAIR):
    """
    :class:`~sb3_cair.CAIR` with the hand-over options that lost (each off by default, which is CAIR):

    :param trust_filter: ``None`` (default), ``"q"`` or ``"soft_q"``: a filter on the trust by Env's critic (the
        Q-filter of Nair et al. 2018, or the trust scaled by how surely Env's twin critics rate Teach's action lower)
    :param engagement_window: ``None`` (default) or ``w`` steps: the trust follows the teacher's engagement
        (:class:`~sb3_cair.cair.trust_factors.EngagementTrust`)
    :param consistency_prior: ``None`` (default) or ``n0 > 0``: the trust scaled by the teacher's consistency with
        Env's critic (Policy Shaping; :class:`~sb3_cair.cair.trust_factors.TeacherConsistency`)
    :param env_bc_coef: 0 (default, off) or the weight of TD3+BC's term on Env's actor, towards its buffer's actions
        (:func:`~sb3_cair.cair.teach_update.train_towards_taken`)
    :param teach_bc_actions: ``"approved"`` (default) or ``"taken"``: the actions ``teach_bc_coef`` pulls Teach
        towards, those the teacher approved or all those the blend took
    :param teach_cql_coef: 0 (default, off) or the weight of CQL's term on Teach's critic
        (:func:`~sb3_cair.cair.teach_update.train_teach_conservative`)
    :param teach_proposal_target: ``False`` (default, SAC's target) or ``True``: Env's TD target bootstraps from the
        better, under Env's target critic, of Env's and Teach's actions at the next state (IBRL's target;
        :class:`~sb3_cair.cair.env_learning.TeachProposalTarget`)
    :param outcome_window: ``None`` (default) or ``w`` episodes (with ``env_episode_share > 0``): the trust follows
        the returns of the training episodes Env's actor acted alone against the blend's, in blocks of ``w`` of Env's
        (:class:`~sb3_cair.cair.trust_factors.OutcomeHandover`)
    :param args: CAIR's positional arguments
    :param kwargs: CAIR's keyword arguments
    """

    takes_handover_options: ClassVar[bool] = True
    #: Env's actor steps on ``env_bc_coef * mean|Q_env| * ||pi_env(s) - a||^2`` over Env's buffer
    _train_env_towards_taken = train_towards_taken
    #: Teach's critic steps on ``teach_cql_coef * mean(Q_teach(s, a_pi) - Q_teach(s, a))`` over Teach's buffer
    _train_teach_conservative = train_teach_conservative

    def __init__(
        self,
        *args: Any,
        trust_filter: str | None = None,
        engagement_window: int | None = None,
        consistency_prior: float | None = None,
        env_bc_coef: float = 0.0,
        teach_bc_actions: str = "approved",
        teach_cql_coef: float = 0.0,
        teach_proposal_target: bool = False,
        outcome_window: int | None = None,
        **kwargs: Any,
    ):
        self._handover_given = dict(
            trust_filter=trust_filter, engagement_window=engagement_window, consistency_prior=consistency_prior,
            env_bc_coef=env_bc_coef, teach_bc_actions=teach_bc_actions, teach_cql_coef=teach_cql_coef,
            teach_proposal_target=teach_proposal_target,
        )  # fmt: skip
        self.outcome_window = check_outcome_window(outcome_window, kwargs.get("env_episode_share", 0.0))
        self._outcome: OutcomeHandover | None = None
        try:
            super().__init__(*args, **kwargs)
        finally:
            del self._handover_given

    def _setup_model(self) -> None:
        super()._setup_model()
        outcome = getattr(self, "_outcome", None)  # (a loaded model's, as saved)
        if self.outcome_window is not None and (outcome is None or len(outcome.returns) != self.n_envs):
            self._outcome = outcome = OutcomeHandover(self.outcome_window, self.n_envs)
        self.policy.outcome_scale = outcome.scale if outcome is not None else 1.0

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: Any, reward: np.ndarray,
                          dones: np.ndarray, infos: list[dict[str, Any]]) -> None:  # fmt: skip
        # who acted each episode, read before CAIR redraws it for the next (outcome_window needs env_episode_share)
        episodes = self._env_episodes if self._outcome is not None else None
        env_acted = episodes.acting.copy() if episodes is not None else None
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self._outcome is not None and env_acted is not None:
            self.policy.outcome_scale = self._outcome.update(reward, dones, env_acted)
        if self._engagement is not None:  # (the mixin has validated every feedback value)
            spoke = [info.get(self.feedback_key, 0) != 0 for info in infos]
            self.policy.engagement_scale = self._engagement.update(spoke)

    def dump_logs(self) -> None:
        if self.engagement_window is not None:
            self.logger.record("rollout/trust_engagement", self.policy.engagement_scale)
        if self._outcome is not None:
            self.logger.record("rollout/trust_outcome", self.policy.outcome_scale)
            self.logger.record("rollout/outcome_z", self._outcome.last_z)
        super().dump_logs()

    def _train_env(self, gradient_steps: int, batch_size: int) -> None:
        if self.teach_proposal_target:  # SAC's update with IBRL's target in place of Env's target critic
            critic_target = self.critic_target
            self.critic_target = proposal = TeachProposalTarget(critic_target, self.teach_actor)  # type: ignore[assignment]
            try:
                super()._train_env(gradient_steps, batch_size)
            finally:
                self.critic_target = critic_target
            self.logger.record("train/teach_proposal_share", proposal.last_teach_share)
        else:
            super()._train_env(gradient_steps, batch_size)
        if self.env_bc_coef > 0.0:
            self._train_env_towards_taken(gradient_steps, batch_size)
        if self._consistency is not None:  # the teacher's consistency with Env's critic after its update
            self.policy.consistency_scale = self._consistency.update(self)
            self.logger.record("train/teacher_consistency", self._consistency.consistency)

    def _train_teach(self, gradient_steps: int, batch_size: int) -> None:
        # CAIR's order, with CQL's term between SAC's update and the pull towards approved actions
        with self._teach_learner():
            super(CAIR, self).train(gradient_steps, batch_size)
        if self.teach_cql_coef > 0.0:
            self._train_teach_conservative(gradient_steps, batch_size)
        if self.teach_bc_coef > 0.0:
            self._train_teach_towards_approved(gradient_steps, batch_size)
