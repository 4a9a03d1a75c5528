from __future__ import annotations

import io
import pathlib
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, get_parameters_by_name, update_learning_rate
from stable_baselines3.sac import SAC

from sb3_cair.cair.policies import (
    CAIRPolicy,
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
    validate_kappa,
    validate_trust,
    validate_trust_filter,
)
from sb3_cair.common.buffers import DictFeedbackReplayBuffer, FeedbackReplayBuffer
from sb3_cair.common.collect import FeedbackCollector, buffer_class_for, merge_policy_options, resolve_policy
from sb3_cair.common.feedback import FEEDBACK_KEY

SelfCAIR = TypeVar("SelfCAIR", bound="CAIR")

#: The blend's settings, kept by the policy: CAIR's argument name -> (the policy's attribute, its validator).
#: ``CAIR.load`` applies them to the policy instead of SB3's attribute update; ``save`` writes the policy's values.
_BLEND_SETTINGS = {
    "kappa": ("kappa", validate_kappa),
    "trust": ("trust_measure", validate_trust),
    "trust_filter": ("trust_filter", validate_trust_filter),
}

# Attributes that SAC's update reads, paired with the Teach learner's counterparts. Exchanging them
# lets the Teach learner be trained by SAC's own ``train`` (same losses, same code), on its own
# networks, buffer, discount, entropy coefficient and learning-rate schedule.
_TEACH_COUNTERPARTS = {
    "actor": "teach_actor",
    "critic": "teach_critic",
    "critic_target": "teach_critic_target",
    "replay_buffer": "teach_buffer",
    "gamma": "teach_gamma",
    "lr_schedule": "teach_lr_schedule",
    "log_ent_coef": "teach_log_ent_coef",
    "ent_coef_optimizer": "teach_ent_coef_optimizer",
    "ent_coef_tensor": "teach_ent_coef_tensor",
    "target_entropy": "teach_target_entropy",
    "batch_norm_stats": "teach_batch_norm_stats",
    "batch_norm_stats_target": "teach_batch_norm_stats_target",
    "_n_updates": "_teach_n_updates",
}
#: Set by SAC for one kind of entropy coefficient only (``log_ent_coef`` for "auto", ``ent_coef_tensor`` for a fixed
#: one): absent on a learner with the other kind, which the swap allows.
_SET_BY_ENT_COEF = frozenset({"log_ent_coef", "ent_coef_tensor", "teach_log_ent_coef", "teach_ent_coef_tensor"})
#: What SAC's ``train`` (and its ``_update_learning_rate``; stable-baselines3 2.9) reads that both learners share:
#: the update rule's settings and plumbing. Every other attribute it reads must be in ``_TEACH_COUNTERPARTS``
#: (``tests/test_run.py`` checks SAC's source against both, so that an SB3 release that renames one fails there).
_SHARED_WITH_TEACH = ("_update_learning_rate", "_current_progress_remaining", "_vec_normalize_env", "logger", "policy",
                      "target_update_interval", "tau", "use_sde")  # fmt: skip


class _PrefixedLogger:
    """Forwards to an SB3 logger, recording ``train/x`` as ``train/teach_x``."""

    def __init__(self, logger: Logger):
        self._logger = logger

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        if key.startswith("train/"):
            key = "train/teach_" + key[len("train/") :]
        self._logger.record(key, value, exclude)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._logger, name)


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

    Paper: "Environment Guided Interactive Reinforcement Learning: Learning from Binary Feedback in
    High-Dimensional Robot Task Environments" (extended abstract); research code: AABL-Lab/IROS2022_CAIR.

    The Env learner's defaults are SAC's, so that ``kappa=0`` is SAC in distribution: CAIR acts from Env's
    actor alone and Env learns as SAC does; Teach still trains, drawing from the same random streams, so a
    seeded run is not SAC's run with that seed step for step. The Teach learner's defaults come from
    the authors' research code: learning rate 1e-3, gamma 0.99, a fixed entropy coefficient of 0.1 (their
    entropy weight 1 with reward scale 10), a buffer of 100_000 transitions.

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
    :param trust: how the trust is measured: ``"kl"`` (the paper's KL divergence, default),
        ``"reference"`` (the authors' code, which divides by sigma instead of sigma^2) or ``"squashed"`` (the gap
        between the squashed means); see ``cair_blend``
    :param trust_filter: ``None`` (the paper's blend, default), ``"q"``: follow Teach in a state only where Env's
        critic rates Teach's action at least as high as Env's own (a Q-filter), or ``"soft_q"``: scale the trust
        by how surely Env's twin critics rate Teach's action below Env's own; see ``CAIRPolicy``
    :param engagement_window: ``None`` (the paper's, default) or a number of steps ``w``: the trust follows the
        teacher's engagement (not in the paper). It is scaled by ``min(1, r_w / r)``, with ``r_w`` the share of
        the last ``w`` steps that carried feedback and ``r`` that share since the teacher first spoke, so that a
        teacher who stops gives control back to Env within about ``w`` steps, while one who keeps their own
        pace, however sparse, keeps the paper's blend
    :param teach_learning_rate: Teach learner's learning rate (float or schedule)
    :param teach_buffer_size: size of the Teach learner's replay buffer (feedback transitions only)
    :param teach_gamma: the Teach learner's discount factor
    :param teach_ent_coef: Teach learner's entropy coefficient (``'auto'``, ``'auto_0.1'`` or a float)
    :param teach_bc_coef: weight of a term (not in the paper; 0 turns it off, the default) that pulls Teach's
        deterministic action towards the actions the teacher approved: after each Teach gradient step, one more
        step of Teach's actor on ``teach_bc_coef * mean|Q_teach| * ||pi_teach(s) - a||^2`` over the approved
        transitions (feedback +1) of a batch from Teach's buffer. The ``mean|Q_teach|`` factor (of that
        batch, not differentiated, at least 1) puts the term on the scale of SAC's actor loss whatever
        ``teach_gamma`` is, as TD3+BC does (its alpha 2.5 is ``teach_bc_coef`` 0.4)
    :param teach_updates_per_feedback: ``None`` (default, the paper's): Teach does as many gradient steps as
        Env. A number ``r > 0``: Teach does ``r`` gradient steps per feedback transition stored since its last
        update (fractions carried over), so that a teacher who speaks on a tenth of the steps costs a tenth of
        Teach's updates; with feedback on every step, ``r = 1`` is the default schedule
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

    feedback_buffer_name: ClassVar[str] = "teach_buffer"
    feedback_learner: ClassVar[str] = "Teach learner"

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: CAIRPolicy
    teach_buffer: ReplayBuffer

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
        trust: str = "kl",
        trust_filter: str | None = None,
        engagement_window: int | None = None,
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
    ):
        policy_class = resolve_policy("CAIR", policy, self.policy_aliases, CAIRPolicy, "SAC")
        action_space = getattr(env, "action_space", None)
        if action_space is not None and not isinstance(action_space, spaces.Box):
            raise ValueError(f"CAIR needs a continuous (Box) action space, got {action_space}.")
        blend = dict(kappa=kappa, trust=trust, trust_filter=trust_filter)
        policy_kwargs = merge_policy_options("CAIR", policy_kwargs, blend)
        for name, value in blend.items():
            policy_kwargs[name] = _BLEND_SETTINGS[name][1](value)
        try:
            teach_bc_coef = float(teach_bc_coef)
        except (TypeError, ValueError):
            raise ValueError(f"teach_bc_coef must be a number >= 0 (0 turns the term off), got {teach_bc_coef!r}.") from None
        if not teach_bc_coef >= 0.0 or teach_bc_coef == float("inf"):
            raise ValueError(f"teach_bc_coef must be a finite number >= 0 (0 turns the term off), got {teach_bc_coef!r}.")
        if teach_updates_per_feedback is not None:
            try:
                teach_updates_per_feedback = float(teach_updates_per_feedback)
            except (TypeError, ValueError):
                teach_updates_per_feedback = float("nan")
            if not 0.0 < teach_updates_per_feedback < float("inf"):
                raise ValueError(
                    "teach_updates_per_feedback must be None (as many Teach updates as Env updates) or a number > 0 "
                    f"(Teach gradient steps per new feedback transition), got {teach_updates_per_feedback!r}."
                )
        if not (isinstance(teach_buffer_size, (int, np.integer)) and teach_buffer_size > 0):
            raise ValueError(f"teach_buffer_size must be a positive integer, got {teach_buffer_size!r}.")
        if not 0.0 <= float(teach_gamma) <= 1.0:
            raise ValueError(f"teach_gamma must be in [0, 1], got {teach_gamma!r}.")
        if engagement_window is not None and (
            isinstance(engagement_window, bool)
            or not isinstance(engagement_window, (int, np.integer))
            or engagement_window < 1
        ):
            raise ValueError(
                f"engagement_window must be None (the paper's blend) or a positive number of steps, got {engagement_window!r}."
            )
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
        self.teach_learning_rate = teach_learning_rate
        self.teach_buffer_size = int(teach_buffer_size)
        self.teach_gamma = float(teach_gamma)
        self.teach_ent_coef = teach_ent_coef
        self.teach_bc_coef = teach_bc_coef
        self.teach_updates_per_feedback = teach_updates_per_feedback
        self._teach_added = 0  # feedback transitions stored so far
        self._teach_added_at_update: int | None = None  # ... when Teach's update schedule last looked
        self._teach_update_credit = 0.0
        self.engagement_window = None if engagement_window is None else int(engagement_window)
        self._engagement_recent: deque[bool] = deque(maxlen=self.engagement_window or 1)
        self._engagement_recent_spoken = 0  # how many of _engagement_recent carried feedback
        self._engagement_steps = 0  # steps since the teacher first spoke
        self._engagement_spoken = 0  # ... and those that carried feedback
        self.teach_buffer = None  # type: ignore[assignment]
        self.teach_log_ent_coef: th.Tensor | None = None
        self.teach_ent_coef_optimizer: th.optim.Adam | None = None
        self.teach_ent_coef_tensor: th.Tensor | None = None
        self._teach_n_updates = 0
        self._reset_rollout_stats()
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup

    def _setup_model(self) -> None:
        super()._setup_model()
        self.teach_lr_schedule = FloatSchedule(self.teach_learning_rate)
        for optimizer in (self.teach_actor.optimizer, self.teach_critic.optimizer):
            update_learning_rate(optimizer, self.teach_lr_schedule(1))
        self.teach_target_entropy = self.target_entropy
        self.teach_batch_norm_stats = get_parameters_by_name(self.teach_critic, ["running_"])
        self.teach_batch_norm_stats_target = get_parameters_by_name(self.teach_critic_target, ["running_"])
        self.teach_log_ent_coef, self.teach_ent_coef_optimizer, self.teach_ent_coef_tensor = None, None, None
        if isinstance(self.teach_ent_coef, str) and self.teach_ent_coef.startswith("auto"):
            init_value = float(self.teach_ent_coef.split("_")[1]) if "_" in self.teach_ent_coef else 1.0
            if not init_value > 0.0:
                raise ValueError(f"The initial value of teach_ent_coef must be greater than 0, got {self.teach_ent_coef!r}.")
            self.teach_log_ent_coef = th.log(th.ones(1, device=self.device) * init_value).requires_grad_(True)
            self.teach_ent_coef_optimizer = th.optim.Adam([self.teach_log_ent_coef], lr=self.teach_lr_schedule(1))
        else:
            try:
                value = float(self.teach_ent_coef)
            except ValueError:
                raise ValueError(
                    f"teach_ent_coef must be 'auto', 'auto_<init>' or a float, got {self.teach_ent_coef!r}."
                ) from None
            self.teach_ent_coef_tensor = th.tensor(value, device=self.device)
        if self.teach_buffer is None:
            buffer_class = buffer_class_for(self.observation_space, FeedbackReplayBuffer, DictFeedbackReplayBuffer)
            self.teach_buffer = buffer_class(
                self.teach_buffer_size,
                self.observation_space,
                self.action_space,
                device=self.device,
                n_envs=1,  # feedback transitions are stored one at a time
            )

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
            self.policy_kwargs.update({name: getattr(self.policy, attr) for name, (attr, _) in _BLEND_SETTINGS.items()})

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
        self._teach_added += 1

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        # The trust logged is the one the blend computed for this very action (no second forward pass);
        # before learning_starts SAC samples uniformly and the policy is not asked.
        self.policy.last_trust = None
        action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        delta = self.policy.last_trust
        if delta is not None and self.kappa > 0:
            self._trust_sum += float(delta.sum())
            self._trust_count += delta.numel()
        return action, buffer_action

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: Any, reward: np.ndarray,
                          dones: np.ndarray, infos: list[dict[str, Any]]) -> None:  # fmt: skip
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self.engagement_window is not None:
            self._follow_engagement(infos)

    def _follow_engagement(self, infos: list[dict[str, Any]]) -> None:
        """Update the trust's engagement factor from this step's feedback (see ``engagement_window``)."""
        recent = self._engagement_recent
        for info in infos:  # (the mixin has validated every value)
            spoke = info.get(self.feedback_key, 0) != 0
            if spoke or self._engagement_steps > 0:
                self._engagement_steps += 1
                self._engagement_spoken += int(spoke)
                if len(recent) == recent.maxlen:  # the oldest step leaves the window
                    self._engagement_recent_spoken -= int(recent[0])
                recent.append(spoke)
                self._engagement_recent_spoken += int(spoke)
        if self._engagement_steps > 0:
            overall = self._engagement_spoken / self._engagement_steps
            self.policy.engagement_scale = min(1.0, self._engagement_recent_spoken / len(recent) / overall)

    def dump_logs(self) -> None:
        self._record_feedback_stats(self.logger)
        if self._trust_count > 0:
            self.logger.record("rollout/trust_mean", self._trust_sum / self._trust_count)
        self.logger.record("rollout/teach_buffer_size", self.teach_buffer.size())
        if self.engagement_window is not None:
            self.logger.record("rollout/trust_engagement", self.policy.engagement_scale)
        self._reset_rollout_stats()
        super().dump_logs()

    # ------------------------------------------------------------------ training

    @contextmanager
    def _teach_learner(self) -> Iterator[None]:
        """Within this context, SAC's attributes are Teach's (and vice versa), and train/ logs are train/teach_."""
        names = list(_TEACH_COUNTERPARTS.items())

        missing = [name for pair in names for name in pair if not hasattr(self, name) and name not in _SET_BY_ENT_COEF]
        if missing:  # a swap of a missing attribute would train Teach with Env's value, silently
            raise AttributeError(
                f"CAIR trains Teach with SAC's own train() by swapping attributes, and {missing} are missing: this "
                "stable-baselines3 release renamed them. Use stable-baselines3 2.9, or update _TEACH_COUNTERPARTS."
            )

        def exchange() -> None:
            for env_name, teach_name in names:
                env_value, teach_value = getattr(self, env_name, None), getattr(self, teach_name, None)
                setattr(self, env_name, teach_value)
                setattr(self, teach_name, env_value)

        logger = self._logger
        exchange()
        self._logger = _PrefixedLogger(logger)  # type: ignore[assignment]
        try:
            yield
        finally:
            self._logger = logger
            exchange()

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        # Env learner: SAC's update on the Env buffer (environment reward).
        super().train(gradient_steps, batch_size)
        # Teach learner: the same update on the feedback buffer, once it holds a batch.
        if self.teach_buffer.size() < batch_size:
            return
        teach_steps = self._teach_gradient_steps(gradient_steps)
        if teach_steps > 0:
            with self._teach_learner():
                super().train(teach_steps, batch_size)
            if self.teach_bc_coef > 0.0:
                self._train_teach_towards_approved(teach_steps, batch_size)

    def _teach_gradient_steps(self, gradient_steps: int) -> int:
        """How many gradient steps Teach does now (``teach_updates_per_feedback``; else Env's count)."""
        if self.teach_updates_per_feedback is None:
            return gradient_steps
        if self._teach_added_at_update is None:  # Teach's first update: count feedback from now on
            self._teach_added_at_update = self._teach_added - 1
        new = self._teach_added - self._teach_added_at_update
        self._teach_added_at_update = self._teach_added
        self._teach_update_credit += self.teach_updates_per_feedback * new
        steps = int(self._teach_update_credit)
        self._teach_update_credit -= steps
        return steps

    def _train_teach_towards_approved(self, gradient_steps: int, batch_size: int) -> None:
        """Teach's actor steps on ``teach_bc_coef * mean|Q_teach| * ||pi_teach(s) - a||^2`` over approved transitions."""
        losses = []
        for _ in range(gradient_steps):
            data = self.teach_buffer.sample(batch_size, env=self._vec_normalize_env)
            approved = data.rewards.flatten() > 0
            if not bool(approved.any()):
                continue
            with th.no_grad():
                q_values = th.cat(self.teach_critic(data.observations, data.actions), dim=1)
                scale = q_values.abs().mean().clamp_min(1.0)
            actions_pi = self.teach_actor(data.observations, deterministic=True)
            squared_error = ((actions_pi - data.actions) ** 2).sum(dim=1)
            loss = self.teach_bc_coef * scale * squared_error[approved].mean()
            self.teach_actor.optimizer.zero_grad()
            loss.backward()
            self.teach_actor.optimizer.step()
            losses.append(float(squared_error[approved].mean().detach()))
        if losses:
            self.logger.record("train/teach_bc_loss", float(np.mean(losses)))

    def learn(
        self: SelfCAIR,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "CAIR",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfCAIR:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ------------------------------------------------------------------ saving

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Any = None,
        include: Any = None,
    ) -> None:
        self._sync_blend_settings()
        super().save(path, exclude=exclude, include=include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfCAIR],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfCAIR:
        """
        Load a model saved by :meth:`save` (SB3's ``load``; the file is a zip archive holding a pickle:
        load only files you trust).

        ``kappa``, ``trust`` and ``trust_filter``, as keywords or in ``custom_objects``, are validated and applied
        to the loaded policy (rl-zoo3's ``--trained-agent`` passes the YAML's values this way), so that training
        continues with them; other keywords act as in SB3.
        """
        custom_objects = dict(custom_objects or {})
        blend: dict[str, Any] = {}
        for source in (custom_objects, kwargs):
            for name in _BLEND_SETTINGS:
                if name in source:
                    value = source.pop(name)
                    if name in blend and blend[name] != value:
                        raise ValueError(f"CAIR.load got two values for {name}: {blend[name]!r} and {value!r}.")
                    blend[name] = value
        blend = {name: _BLEND_SETTINGS[name][1](value) for name, value in blend.items()}  # before anything is loaded
        model = super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
        for name in _BLEND_SETTINGS:  # written by older versions, which let these keywords into the instance dict
            model.__dict__.pop(name, None)
        for name, value in blend.items():
            setattr(model.policy, _BLEND_SETTINGS[name][0], value)
        model._sync_blend_settings()
        return model

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "teach_actor",
            "teach_critic",
            "teach_critic_target",
            "teach_buffer",
            "teach_batch_norm_stats",
            "teach_batch_norm_stats_target",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        state_dicts += ["teach_actor.optimizer", "teach_critic.optimizer"]
        if self.teach_ent_coef_optimizer is not None:
            state_dicts.append("teach_ent_coef_optimizer")
            variables.append("teach_log_ent_coef")
        else:
            variables.append("teach_ent_coef_tensor")
        return state_dicts, variables
