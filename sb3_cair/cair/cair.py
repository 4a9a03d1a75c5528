"""
CAIR, the algorithm: SAC with a second learner (Teach) trained on a teacher's feedback, acting from a blend of both.

Where things are: the blend and the policy that holds both actor-critics in :mod:`sb3_cair.cair.policies`; Teach's
update (SAC's own ``train`` on swapped attributes), its schedule, entropy coefficient and the options beyond the paper
in :mod:`sb3_cair.cair.teach_update`; reading the feedback from ``info`` and crediting it to past steps in
:mod:`sb3_cair.common.collect` (the mixin this class starts with). This module wires them into SB3's ``SAC``: the
constructor, the setup of Teach beside SAC's own, collecting, training, saving and loading.

Sources: the paper ("Environment Guided Interactive Reinforcement Learning: Learning from Binary Feedback in
High-Dimensional Robot Task Environments", extended abstract) for the learners and the blend; the authors' research
code (AABL-Lab/IROS2022_CAIR) for Teach's defaults and the ``"reference"`` trust; SB3's ``SAC`` for everything else.
"""

from __future__ import annotations

import io
import pathlib
import warnings
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.sac import SAC

from sb3_cair.cair.env_learning import EnvEpisodes, check_env_learning_options
from sb3_cair.cair.policies import (
    BLEND_SETTINGS,
    OLD_TRUST_MEASURE,
    CAIRPolicy,
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
    blend_policy_kwargs,
    pop_blend_settings,
    validate_kappa,
)
from sb3_cair.cair.teach_update import (
    TEACH_NOT_PICKLED,
    TeachSchedule,
    check_options,
    init_teach_state,
    migrate_saved_state,
    setup_teach,
    teach_learner,
    train_towards_approved,
    warn_handover_options,
)
from sb3_cair.cair.trust_factors import EngagementTrust, TeacherConsistency
from sb3_cair.common.collect import FeedbackCollector, resolve_policy
from sb3_cair.common.feedback import FEEDBACK_KEY

SelfCAIR = TypeVar("SelfCAIR", bound="CAIR")

#: The options that lost in the benchmarks, off in CAIR: :class:`sb3_cair.experimental.HandoverCAIR` takes them (the
#: code they switch on is kept with Teach's update, the policy's blend and Env's learning): the hand-over study's six
#: and IBRL's target for Env and the outcome hand-over (``outcome_window``) of the env-learning ablation.
HANDOVER_OPTIONS: dict[str, Any] = dict(trust_filter=None, engagement_window=None, consistency_prior=None,
                                        env_bc_coef=0.0, teach_bc_actions="approved", teach_cql_coef=0.0,
                                        teach_proposal_target=False, outcome_window=None)  # fmt: skip


class CAIR(FeedbackCollector, SAC):
    """
    Continuous Action-space Interactive Reinforcement learning (CAIR).

    Learns at once from the environment's reward and from a teacher's binary feedback (+1 good, -1 bad,
    0 silent) read from each step's ``info`` (see :mod:`sb3_cair.common.feedback`). Two SAC learners:
    **Env** (SAC's own ``actor``, ``critic``, ``critic_target`` and entropy coefficient), trained on every
    transition with the environment reward, and **Teach** (``teach_actor``, ``teach_critic``,
    ``teach_critic_target``, its own entropy coefficient and optimizers), trained by the same SAC update on
    only the transitions that received feedback, with reward = feedback. CAIR acts from
    ``Normal(mu, sigma_env)`` squashed by ``tanh``, where ``mu`` blends the two pre-squash means with the
    per-dimension trust ``delta = min(tanh(KL), kappa)`` (:func:`sb3_cair.cair.policies.cair_blend`).

    The Env learner's defaults are SAC's, so that ``kappa=0`` is SAC in distribution: CAIR acts from Env's
    actor alone and Env learns as SAC does; Teach still trains, drawing from the same random streams, so a
    seeded run is not SAC's run with that seed step for step. The Teach learner's defaults come from
    the authors' research code: learning rate 1e-3, gamma 0.99, a fixed entropy coefficient of 0.1 (their
    entropy weight 1 with reward scale 10), a buffer of 100_000 transitions.

    The hand-over options that lost in the benchmarks (the documentation's "What was tried") are not CAIR's:
    :class:`sb3_cair.experimental.HandoverCAIR` takes them, to reproduce those results.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy or a CAIRPolicy subclass)
    :param env: The environment to learn from (if registered in Gym, can be str). Its step ``info`` must carry
        the teacher's feedback: wrap it with a teacher from :mod:`sb3_cair.teachers`.
    :param learning_rate: Env learner's learning rate for adam, or a schedule of the progress remaining (1 to 0)
    :param buffer_size: size of the Env learner's replay buffer
    :param learning_starts: how many steps to collect (uniform random actions) before learning starts
    :param batch_size: Minibatch size for each gradient update of either learner
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1) of both learners
    :param gamma: the Env learner's discount factor
    :param train_freq: Update the model every ``train_freq`` steps, or a tuple like ``(5, "step")``
    :param gradient_steps: How many gradient steps each learner does after each rollout (-1: as many as steps)
    :param action_noise: the action noise type (None by default), added to the blended action
    :param replay_buffer_class: Env learner's replay buffer class (``None``: chosen automatically)
    :param replay_buffer_kwargs: Keyword arguments to pass to the Env replay buffer on creation
    :param optimize_memory_usage: memory efficient variant of the Env replay buffer
    :param n_steps: n-step returns for the Env learner (see SAC)
    :param ent_coef: Env learner's entropy coefficient (``'auto'``, ``'auto_0.1'`` or a float)
    :param target_update_interval: update both target networks every ``target_update_interval`` gradient steps
    :param target_entropy: target entropy of both learners when their coefficient is learned
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE)
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
    :param use_sde_at_warmup: Whether to use gSDE instead of uniform sampling during the warm up phase
    :param kappa: the maximum trust put in the teacher's policy, in [0, 1] (0.9 in the reference code);
        ``kappa=0`` acts exactly as the Env actor
    :param trust_measure: how the trust is measured: ``"kl"`` (the paper's KL divergence, default),
        ``"reference"`` (the authors' code, which divides by sigma instead of sigma^2) or ``"squashed"`` (the gap
        between the squashed means); see ``cair_blend``
    :param trust: the old name of ``trust_measure`` (a ``FutureWarning``; it goes in the next release)
    :param env_episode_share: the share of training episodes that Env's actor acts alone (not in the paper; 0, the
        default, is the paper's: the blend acts always), drawn at each episode's start, so that Env's critic sees
        what its own actions lead to; the teacher's feedback on those steps still trains Teach. See
        :class:`~sb3_cair.cair.env_learning.EnvEpisodes`. (LayerNorm in both critics, the third remedy for Env
        learning from the blend's data, is ``policy_kwargs=dict(critic_layer_norm=True)``; IBRL's target, which lost,
        is :class:`~sb3_cair.experimental.HandoverCAIR`'s ``teach_proposal_target``.)
    :param teach_learning_rate: Teach learner's learning rate (float or schedule)
    :param teach_buffer_size: size of the Teach learner's replay buffer (feedback transitions only)
    :param teach_gamma: the Teach learner's discount factor
    :param teach_ent_coef: Teach learner's entropy coefficient (``'auto'``, ``'auto_0.1'`` or a float)
    :param teach_bc_coef: weight of a term (not in the paper; 0, the default, turns it off) that pulls Teach's
        deterministic action towards the actions the teacher approved, on the scale of SAC's actor loss as in TD3+BC
        (its alpha 2.5 is ``teach_bc_coef`` 0.4); see :func:`~sb3_cair.cair.teach_update.train_towards_approved`
    :param teach_updates_per_feedback: ``None`` (default, the paper's): Teach does as many gradient steps as
        Env. A number ``r > 0``: ``r`` gradient steps per feedback transition stored since its last update, so
        that a teacher who speaks on a tenth of the steps costs a tenth of Teach's updates
    :param feedback_key: the ``info`` key the teacher writes its feedback under
    :param feedback_horizon: how many past transitions of each environment delayed feedback may still be
        credited to (``info["<feedback_key>_steps_ago"]``, see :mod:`sb3_cair.common.feedback`)
    :param stats_window_size: Window size for the rollout logging (episodes)
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    #: whether the constructor takes HANDOVER_OPTIONS (HandoverCAIR's) and training applies them
    takes_handover_options: ClassVar[bool] = False
    feedback_buffer_name: ClassVar[str] = "teach_buffer"
    feedback_learner: ClassVar[str] = "Teach learner"

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: CAIRPolicy
    teach_buffer: ReplayBuffer
    # CAIR's own options and Teach's state (sb3_cair.cair.teach_update.init_teach_state), then beside SAC's own (setup_teach)
    teach_learning_rate: float | Schedule
    teach_buffer_size: int
    teach_gamma: float
    teach_ent_coef: str | float
    teach_bc_coef: float
    teach_bc_actions: str
    teach_cql_coef: float
    env_bc_coef: float
    teach_updates_per_feedback: float | None
    engagement_window: int | None
    consistency_prior: float | None
    teach_log_ent_coef: th.Tensor | None
    teach_ent_coef_optimizer: th.optim.Adam | None
    teach_ent_coef_tensor: th.Tensor | None
    _teach_schedule: TeachSchedule
    _teach_n_updates: int
    _engagement: EngagementTrust | None
    _consistency: TeacherConsistency | None
    teach_proposal_target: bool
    env_episode_share: float
    _env_episodes: EnvEpisodes | None
    teach_lr_schedule: Schedule
    teach_target_entropy: str | float
    teach_batch_norm_stats: list[th.Tensor]
    teach_batch_norm_stats_target: list[th.Tensor]

    def __init__(
        self,
        policy: str | type[CAIRPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        kappa: float = 0.9,
        trust_measure: str = "kl",
        env_episode_share: float = 0.0,
        teach_learning_rate: float | Schedule = 1e-3,
        teach_buffer_size: int = 100_000,
        teach_gamma: float = 0.99,
        teach_ent_coef: str | float = 0.1,
        teach_bc_coef: float = 0.0,
        teach_updates_per_feedback: float | None = None,
        feedback_key: str = FEEDBACK_KEY,
        feedback_horizon: int = 100,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        trust: str | None = None,
    ):
        policy_class = resolve_policy("CAIR", policy, self.policy_aliases, CAIRPolicy, "SAC")
        action_space = getattr(env, "action_space", None)
        if action_space is not None and not isinstance(action_space, spaces.Box):
            raise ValueError(f"CAIR needs a continuous (Box) action space, got {action_space}.")
        handover = {**HANDOVER_OPTIONS, **getattr(self, "_handover_given", {})}  # (HandoverCAIR's, before this)
        policy_kwargs = blend_policy_kwargs("CAIR", policy_kwargs, kappa, trust_measure, trust, handover.pop("trust_filter"))
        teach_proposal_target = handover.pop("teach_proposal_target")
        handover.pop("outcome_window")  # (HandoverCAIR's own: it keeps and applies it)
        teach_options = check_options(
            teach_learning_rate=teach_learning_rate, teach_buffer_size=teach_buffer_size, teach_gamma=teach_gamma,
            teach_ent_coef=teach_ent_coef, teach_bc_coef=teach_bc_coef,
            teach_updates_per_feedback=teach_updates_per_feedback, **handover,
        )  # fmt: skip
        env_options = check_env_learning_options(teach_proposal_target, env_episode_share)
        self._init_feedback(feedback_key, feedback_horizon)  # checked before SB3 builds anything

        super().__init__(
            policy_class,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        init_teach_state(self, teach_options)  # Teach's options and state before its networks (setup_teach)
        for name, value in env_options.items():
            setattr(self, name, value)
        self._env_episodes = None
        self._reset_rollout_stats()
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup

    def _setup_model(self) -> None:
        if OLD_TRUST_MEASURE in self.policy_kwargs:  # a model saved before the rename, loading
            self.policy_kwargs["trust_measure"] = self.policy_kwargs.pop(OLD_TRUST_MEASURE)
        super()._setup_model()
        setup_teach(self)
        episodes = getattr(self, "_env_episodes", None)  # (a loaded model's, as saved)
        if self.env_episode_share > 0.0 and (episodes is None or len(episodes.acting) != self.n_envs):
            self._env_episodes = EnvEpisodes(self.env_episode_share, self.n_envs, self.seed)

    def _create_aliases(self) -> None:
        super()._create_aliases()
        self.teach_actor = self.policy.teach_actor
        self.teach_critic = self.policy.teach_critic
        self.teach_critic_target = self.policy.teach_critic_target

    # ------------------------------------------------------------------ the blend's knobs

    @property
    def kappa(self) -> float:
        """The maximum trust put in the teacher's policy (kept by the policy, saved with it)."""
        return self.policy.kappa if hasattr(self, "policy") else self.policy_kwargs["kappa"]

    @kappa.setter
    def kappa(self, value: float) -> None:
        self.policy_kwargs["kappa"] = validate_kappa(value)
        if hasattr(self, "policy"):
            self.policy.kappa = value

    def _sync_blend_settings(self) -> None:
        """Copy the policy's blend settings (which users may set on ``model.policy``) into what is saved."""
        if hasattr(self, "policy"):
            self.policy_kwargs.update({name: getattr(self.policy, attr) for name, (attr, _) in BLEND_SETTINGS.items()})

    def trust(self, observation: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        """
        The per-dimension trust ``delta`` CAIR puts in the teacher's policy.

        :param observation: one observation or a batch of them
        :return: array of shape (batch, action_dim); a single observation gives a batch of one
        """
        self.policy.set_training_mode(False)
        obs_tensor, _ = self.policy.obs_to_tensor(observation)
        return self.policy.trust(obs_tensor).cpu().numpy()

    # ------------------------------------------------------------------ collecting

    def _reset_rollout_stats(self) -> None:
        self._reset_feedback_stats()
        self._trust_sum = 0.0
        self._trust_count = 0

    def _credit(
        self, obs: Any, next_obs: Any, action: np.ndarray, feedback: int, done: Any, info: dict, weight: float
    ) -> None:
        # The Teach learner's reward is the feedback itself: every credited transition in full (weights unused).
        self.teach_buffer.add(obs, next_obs, action, np.array([float(feedback)]), np.array([done]), [info])
        self._teach_schedule.added += 1

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        # The trust logged is the one the blend computed for this very action (no second forward pass);
        # before learning_starts SAC samples uniformly and the policy is not asked.
        self.policy.last_trust = None
        if self._env_episodes is not None:  # Env's actor alone in the episodes that are Env's
            self.policy.env_acts = self._env_episodes.mask()
        try:
            action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        finally:
            self.policy.env_acts = None
        delta = self.policy.last_trust
        if delta is not None and self.kappa > 0:
            self._trust_sum += float(delta.sum())
            self._trust_count += delta.numel()
        return action, buffer_action

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: Any, reward: np.ndarray,
                          dones: np.ndarray, infos: list[dict[str, Any]]) -> None:  # fmt: skip
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self._env_episodes is not None:
            self._env_episodes.episodes_ended(dones)

    def dump_logs(self) -> None:
        self._record_feedback_stats(self.logger)
        if self._trust_count > 0:
            self.logger.record("rollout/trust_mean", self._trust_sum / self._trust_count)
        self.logger.record("rollout/teach_buffer_size", self.teach_buffer.size())
        if self._env_episodes is not None and self._env_episodes.episodes > 0:
            self.logger.record("rollout/env_episodes", self._env_episodes.env_episodes / self._env_episodes.episodes)
        self._reset_rollout_stats()
        super().dump_logs()

    # ------------------------------------------------------------------ training

    #: within this context, SAC's attributes are Teach's (and vice versa), and train/ logs are train/teach_
    _teach_learner = teach_learner
    #: Teach's actor steps on ``teach_bc_coef * mean|Q_teach| * ||pi_teach(s) - a||^2`` over approved transitions
    _train_teach_towards_approved = train_towards_approved

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self._train_env(gradient_steps, batch_size)
        # Teach learner: the same update on the feedback buffer, once it holds a batch.
        if self.teach_buffer.size() < batch_size:
            return
        teach_steps = self._teach_schedule.steps(gradient_steps)  # teach_updates_per_feedback, else Env's count
        if teach_steps > 0:
            self._train_teach(teach_steps, batch_size)

    def _train_env(self, gradient_steps: int, batch_size: int) -> None:
        """Env learner: SAC's update on the Env buffer (environment reward)."""
        super().train(gradient_steps, batch_size)

    def _train_teach(self, gradient_steps: int, batch_size: int) -> None:
        """Teach learner: SAC's update on the feedback buffer (reward = feedback), then ``teach_bc_coef``'s term."""
        with self._teach_learner():
            super().train(gradient_steps, batch_size)
        if self.teach_bc_coef > 0.0:
            self._train_teach_towards_approved(gradient_steps, batch_size)

    def learn(self: SelfCAIR, total_timesteps: int, callback: MaybeCallback = None, log_interval: int = 4,
              tb_log_name: str = "CAIR", reset_num_timesteps: bool = True, progress_bar: bool = False,
              ) -> SelfCAIR:  # fmt: skip
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)

    # ------------------------------------------------------------------ saving

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude: Any = None, include: Any = None) -> None:
        self._sync_blend_settings()
        super().save(path, exclude=exclude, include=include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfCAIR], path: str | pathlib.Path | io.BufferedIOBase, env: GymEnv | None = None,
        device: th.device | str = "auto", custom_objects: dict[str, Any] | None = None, print_system_info: bool = False,
        force_reset: bool = True, **kwargs: Any,
    ) -> SelfCAIR:  # fmt: skip
        """
        Load a model saved by :meth:`save` (SB3's ``load``; the file is a zip archive holding a pickle:
        load only files you trust).

        ``kappa``, ``trust_measure`` and ``trust_filter``, as keywords or in ``custom_objects``, are validated and applied
        to the loaded policy (rl-zoo3's ``--trained-agent`` passes the YAML's values this way), so that training
        continues with them; other keywords act as in SB3.
        """
        custom_objects = dict(custom_objects or {})
        blend = pop_blend_settings(custom_objects, kwargs)  # checked before anything is loaded
        with warnings.catch_warnings():  # a model saved before 0.2 names Teach's schedule by the module's old path
            warnings.filterwarnings("ignore", message="sb3_cair.cair.teach is renamed", category=DeprecationWarning)
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        migrate_saved_state(model, blend)
        model._sync_blend_settings()
        if not cls.takes_handover_options:
            warn_handover_options(model, HANDOVER_OPTIONS)
        return model

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *TEACH_NOT_PICKLED]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        state_dicts += ["teach_actor.optimizer", "teach_critic.optimizer"]
        if self.teach_ent_coef_optimizer is not None:
            state_dicts.append("teach_ent_coef_optimizer")
            variables.append("teach_log_ent_coef")
        else:
            variables.append("teach_ent_coef_tensor")
        return state_dicts, variables
