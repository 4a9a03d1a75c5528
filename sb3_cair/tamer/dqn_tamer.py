"""
DQN-TAMER (Arakawa et al. 2018) and Deep TAMER (Warnell et al. 2018): learners of a discrete task that model the
teacher's feedback with ``H(s, a)``, read from the same feedback contract as CAIR (:mod:`sb3_cair.common.feedback`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.dqn import DQN

from sb3_cair.common.collect import FeedbackCollector, buffer_class_for, merge_policy_options, resolve_policy
from sb3_cair.common.feedback import FEEDBACK_KEY
from sb3_cair.tamer.buffers import DictWeightedFeedbackBuffer, WeightedFeedbackBuffer
from sb3_cair.tamer.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, TAMERPolicy, validate_alpha

SelfDQNTAMER = TypeVar("SelfDQNTAMER", bound="DQNTAMER")


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}.")
    return int(value)


def _positive_float(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if isinstance(value, bool) or not (math.isfinite(number) and number > 0.0):
        raise ValueError(f"{name} must be a positive number, got {value!r}.")
    return number


class DQNTAMER(FeedbackCollector, DQN):
    """
    DQN-TAMER: SB3's DQN on the environment's reward, plus a model ``H(s, a)`` of the teacher's feedback learned as
    in Deep TAMER; it acts epsilon-greedy on ``alpha_q * Q(s, a) + alpha_h * H(s, a)``, and ``alpha_h`` is multiplied
    by ``alpha_h_decay`` at every step, so the reliance on the teacher fades.

    Feedback is read from each step's ``info`` (+1, -1, or 0 for silence), credited to the transition(s) it is
    about (``info["feedback_steps_ago"]``, with ``info["feedback_weights"]`` when it is spread over several: see
    :mod:`sb3_cair.common.feedback` and :class:`sb3_cair.teachers.CreditWindow`), and stored in a feedback buffer
    with its weight. ``H`` is fitted by the weighted squared error ``sum w (H(s, a) - f)^2 / sum w``: one gradient
    step on the transitions a new feedback credits, as soon as it arrives, and one on a batch from the feedback
    buffer every ``h_train_freq`` steps (Deep TAMER's two kinds of update). ``H`` learns from the first step, but
    until ``learning_starts`` SB3 acts uniformly at random, as with DQN (``h_from_start`` changes that).

    Defaults: DQN's, except those below. The paper (arXiv:1810.11748) does not state its action rule's constants;
    ``alpha_q = alpha_h = 1``, ``alpha_h *= 0.9999`` a step, epsilon from 0.3 to 0.1, a feedback buffer of 10,000 and
    feedback batches of 16 are those of two public reimplementations; ``h_learning_rate = 1e-4`` and gradient-norm
    clipping at 1 are CREW's Deep TAMER's; ``h_train_freq = 10`` is this package's choice (Deep TAMER updates from its
    buffer "at a fixed interval" without one stated in our sources).

    Three options beyond the paper, each off by default (the paper's setting): ``h_standardize_inputs`` (H's inputs
    standardized by their running statistics), ``h_scale="q"`` (H's term on Q's scale in each state, so that it can
    still move the argmax once Q's values are tens; see :mod:`sb3_cair.tamer.policies`) and ``h_from_start`` (the
    action rule acts from the first step, epsilon-greedy on ``alpha_q * Q + alpha_h * H``, instead of SB3's
    uniformly random warm-up until ``learning_starts``: ``H`` guides the robot while a person first teaches it).

    :param policy: ``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy`` or a :class:`TAMERPolicy` subclass
    :param env: a discrete-action environment whose step ``info`` carries the teacher's feedback
    :param alpha_q: the weight of ``Q`` in the action rule
    :param alpha_h: the weight of ``H`` at the start
    :param alpha_h_decay: the factor applied to ``alpha_h`` at every environment step, in (0, 1] (1: no decay)
    :param h_learning_rate: the learning rate of ``H``'s Adam optimizer
    :param h_buffer_size: how many feedback transitions the feedback buffer keeps
    :param h_batch_size: the batch of each update from the feedback buffer
    :param h_train_freq: environment steps between two updates from the feedback buffer
    :param h_max_grad_norm: gradient-norm clipping of ``H``'s updates
    :param h_standardize_inputs: standardize ``H``'s inputs by their running mean and variance (Box observations)
    :param h_scale: ``None`` (the paper's rule) or ``"q"``: ``H``'s term scaled to ``Q``'s spread over the actions
    :param h_from_start: act with the action rule from the first step (no uniformly random warm-up)
    :param feedback_key: the ``info`` key the teacher writes its feedback under
    :param feedback_horizon: how many past transitions of each environment feedback may still be credited to
    :param kwargs: the remaining arguments are DQN's (``learning_rate``, ``buffer_size``, ``exploration_*`` ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    feedback_buffer_name: ClassVar[str] = "h_buffer"
    feedback_learner: ClassVar[str] = "feedback model H"
    policy: TAMERPolicy
    h_buffer: WeightedFeedbackBuffer | DictWeightedFeedbackBuffer

    def __init__(
        self,
        policy: str | type[TAMERPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 32,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        target_update_interval: int = 10000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 0.3,
        exploration_final_eps: float = 0.1,
        max_grad_norm: float = 10,
        alpha_q: float = 1.0,
        alpha_h: float = 1.0,
        alpha_h_decay: float = 0.9999,
        h_learning_rate: float = 1e-4,
        h_buffer_size: int = 10_000,
        h_batch_size: int = 16,
        h_train_freq: int = 10,
        h_max_grad_norm: float = 1.0,
        h_standardize_inputs: bool = False,
        h_scale: str | None = None,
        h_from_start: bool = False,
        feedback_key: str = FEEDBACK_KEY,
        feedback_horizon: int = 100,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        name = type(self).__name__
        policy_class = resolve_policy(name, policy, self.policy_aliases, TAMERPolicy, "DQN")
        action_space = getattr(env, "action_space", None)
        if action_space is not None and not isinstance(action_space, spaces.Discrete):
            raise ValueError(
                f"{name} needs a discrete (Discrete) action space, got {action_space}: for continuous actions use CAIR, "
                "or discretize the task (RobotPushMultiDiscrete-v0 is Robot Push Multi with discrete actions)."
            )
        policy_options = dict(alpha_q=alpha_q, alpha_h=alpha_h, h_learning_rate=h_learning_rate,
                              h_standardize_inputs=h_standardize_inputs, h_scale=h_scale)  # fmt: skip
        # TAMERPolicy checks them (a finite weight >= 0, not both 0; a positive learning rate ...) when it is built.
        policy_kwargs = merge_policy_options(name, policy_kwargs, policy_options)
        if not isinstance(h_from_start, bool):
            raise ValueError(f"h_from_start must be True or False, got {h_from_start!r}.")
        self.h_from_start = h_from_start
        decay = validate_alpha("alpha_h_decay", alpha_h_decay)
        if not 0.0 < decay <= 1.0:
            raise ValueError(f"alpha_h_decay must be in (0, 1] (1: alpha_h stays as it is), got {alpha_h_decay!r}.")
        self._init_feedback(feedback_key, feedback_horizon)  # checked before SB3 builds anything
        self.alpha_h_decay = decay
        self.h_buffer_size = _positive_int("h_buffer_size", h_buffer_size)
        self.h_batch_size = _positive_int("h_batch_size", h_batch_size)
        self.h_train_freq = _positive_int("h_train_freq", h_train_freq)
        self.h_max_grad_norm = _positive_float("h_max_grad_norm", h_max_grad_norm)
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
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.h_buffer = None  # type: ignore[assignment]
        self._h_n_updates = 0
        self._h_steps_since_update = 0
        self._h_new: list[int] = []  # feedback-buffer indices credited since the last step
        self._h_losses: list[float] = []
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.h_buffer is None:
            buffer_class = buffer_class_for(self.observation_space, WeightedFeedbackBuffer, DictWeightedFeedbackBuffer)
            self.h_buffer = buffer_class(
                self.h_buffer_size, self.observation_space, self.action_space, device=self.device, n_envs=1
            )

    def _create_aliases(self) -> None:
        super()._create_aliases()
        self.h_net = self.policy.h_net

    @property
    def alpha_q(self) -> float:
        """The weight of ``Q`` in the action rule (kept by the policy, saved with it)."""
        return float(self.policy.alphas[0])

    @property
    def alpha_h(self) -> float:
        """The weight of ``H`` in the action rule now (kept by the policy, saved with it)."""
        return float(self.policy.alphas[1])

    @alpha_h.setter
    def alpha_h(self, value: float) -> None:
        self.policy.alphas[1] = validate_alpha("alpha_h", value)

    def feedback_model(self, observation: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        """``H(s, a)`` for every action: shape (batch, n_actions); a single observation gives a batch of one."""
        self.policy.set_training_mode(False)
        obs_tensor, _ = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            return self.policy.h_values(obs_tensor).cpu().numpy()

    # ------------------------------------------------------------------ collecting and H's updates

    def _credit(
        self, obs: Any, next_obs: Any, action: np.ndarray, feedback: int, done: Any, info: dict, weight: float
    ) -> None:
        if weight <= 0.0:
            return
        index = self.h_buffer.add_weighted(
            obs, next_obs, action, np.array([float(feedback)]), np.array([done]), [info], weight
        )
        self._h_new.append(index)

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        # h_from_start: no uniformly random warm-up; the action rule (epsilon-greedy on alpha_q Q + alpha_h H) acts.
        return super()._sample_action(0 if self.h_from_start else learning_starts, action_noise, n_envs)

    def _on_step(self) -> None:
        if self.policy.h_standardize_inputs and self._last_obs is not None:  # the state just reached, as H sees it
            obs_tensor, _ = self.policy.obs_to_tensor(self._last_obs)
            assert isinstance(obs_tensor, th.Tensor)  # Box observations (the policy checks it)
            self.policy.update_h_input_stats(obs_tensor)
        super()._on_step()  # DQN: target network, exploration rate
        if self.alpha_h_decay < 1.0:
            self.policy.alphas[1] *= self.alpha_h_decay**self.n_envs
        if self._h_new:  # an update on the transitions the new feedback is about
            indices = np.array(self._h_new[-self.h_buffer_size :])
            self._h_new = []
            self._train_h(*self.h_buffer.get_weighted(indices, env=self._vec_normalize_env))
        self._h_steps_since_update += self.n_envs
        if self._h_steps_since_update >= self.h_train_freq and self.h_buffer.size() > 0:
            self._h_steps_since_update = 0
            self._train_h(*self.h_buffer.sample_weighted(self.h_batch_size, env=self._vec_normalize_env))

    def _train_h(self, data: Any, weights: th.Tensor) -> None:
        """One gradient step of ``H`` on ``sum w (H(s, a) - f)^2 / sum w``."""
        self.policy.set_training_mode(True)
        predicted = th.gather(self.policy.h_values(data.observations), dim=1, index=data.actions.long()).flatten()
        squared = (predicted - data.rewards.flatten()) ** 2
        loss = (weights * squared).sum() / weights.sum().clamp_min(1e-8)
        optimizer = self.policy.h_optimizer
        optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.h_net.parameters(), self.h_max_grad_norm)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)  # leave no gradient for DQN's clipping over all the policy's parameters
        self.policy.set_training_mode(False)
        self._h_n_updates += 1
        self._h_losses.append(float(loss.detach()))

    def dump_logs(self) -> None:
        self._record_feedback_stats(self.logger)
        if self._h_losses:
            self.logger.record("train/h_loss", float(np.mean(self._h_losses)))
            self._h_losses = []
        self.logger.record("train/h_n_updates", self._h_n_updates, exclude="tensorboard")
        self.logger.record("train/alpha_h", self.alpha_h)
        self.logger.record("rollout/h_buffer_size", self.h_buffer.size())
        super().dump_logs()

    def learn(
        self: SelfDQNTAMER,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "DQNTAMER",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDQNTAMER:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ------------------------------------------------------------------ saving

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "h_net", "h_buffer", "_h_new", "_h_losses"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "policy.h_optimizer"], variables

    def _check_loaded_feedback_buffer(self, buffer: Any, path: Any) -> None:
        if not isinstance(buffer, (WeightedFeedbackBuffer, DictWeightedFeedbackBuffer)):
            raise ValueError(
                f"{path} holds a feedback buffer of type {type(buffer).__name__}, not the weighted feedback buffer of "
                f"{type(self).__name__} (a CAIR file?): give a file written by {type(self).__name__}.save_replay_buffer."
            )


class DeepTAMER(DQNTAMER):
    """
    Deep TAMER (Warnell et al. 2018): learns ``H(s, a)``, the teacher's feedback, from feedback alone, and acts
    greedily on it. DQN-TAMER with the reward side off: ``alpha_q = 0``, no Q update, no epsilon, ``alpha_h``
    constant, and a reward replay buffer of one transition (nothing learns from it). Credit assignment, the feedback
    buffer and ``H``'s updates are DQN-TAMER's (see :class:`DQNTAMER`), as are the other arguments.
    """

    def __init__(
        self,
        policy: str | type[TAMERPolicy],
        env: GymEnv | str,
        buffer_size: int = 1,
        learning_starts: int = 0,
        exploration_initial_eps: float = 0.0,
        exploration_final_eps: float = 0.0,
        alpha_h_decay: float = 1.0,
        **kwargs: Any,
    ) -> None:
        for fixed in ("alpha_q",):
            if kwargs.get(fixed, 0.0) != 0.0:
                raise ValueError(f"DeepTAMER acts on H alone ({fixed}=0): for a Q term, use DQNTAMER.")
        kwargs["alpha_q"] = 0.0
        super().__init__(
            policy,
            env,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            alpha_h_decay=alpha_h_decay,
            **kwargs,
        )

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """No Q update: Deep TAMER learns from feedback only (``H`` is updated as feedback arrives)."""

    def learn(  # type: ignore[override]
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "DeepTAMER",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> DeepTAMER:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
