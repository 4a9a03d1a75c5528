"""
CAIR's Teach learner (its update and state), apart from the algorithm that holds it:

- ``teach_learner``: SAC's own ``train()`` run on Teach's networks, buffer and settings, by swapping the attributes
  it reads (``TEACH_COUNTERPARTS``; ``SHARED_WITH_TEACH`` lists what both learners share);
- ``setup_teach``: Teach's counterparts of what ``SAC._setup_model`` sets up for Env;
- ``entropy_coefficient``: Teach's entropy coefficient, set up by SAC's rule for ``ent_coef``;
- ``TeachSchedule``: how many gradient steps Teach does per update (``teach_updates_per_feedback``);
- ``train_towards_approved``: the optional term that pulls Teach's actor towards the approved actions;
- ``train_teach_conservative``: the optional conservative term on Teach's critic (``teach_cql_coef``);
- the optional trust factors ``EngagementTrust`` and ``TeacherConsistency`` are in :mod:`sb3_cair.cair.trust_factors`;
- ``check_options``: the checks of CAIR's own constructor arguments, before SB3 builds anything, and
  ``init_teach_state``: those arguments and Teach's state on the model, before ``setup_teach``;
- ``migrate_saved_state``: a loaded model's state from earlier versions, and the blend settings given to ``load``.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import FloatSchedule, get_parameters_by_name, update_learning_rate

from sb3_cair.cair.policies import BLEND_SETTINGS
from sb3_cair.cair.trust_factors import EngagementTrust, TeacherConsistency
from sb3_cair.common.buffers import DictFeedbackReplayBuffer, FeedbackReplayBuffer
from sb3_cair.common.collect import buffer_class_for

if TYPE_CHECKING:
    from sb3_cair.cair.cair import CAIR

#: Attributes that SAC's update reads, paired with the Teach learner's counterparts. Exchanging them lets the Teach
#: learner be trained by SAC's own ``train`` (same losses, same code), on its own networks, buffer, discount, entropy
#: coefficient and learning-rate schedule.
TEACH_COUNTERPARTS = {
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
SET_BY_ENT_COEF = frozenset({"log_ent_coef", "ent_coef_tensor", "teach_log_ent_coef", "teach_ent_coef_tensor"})
#: What SAC's ``train`` (and its ``_update_learning_rate``; stable-baselines3 2.9) reads that both learners share:
#: the update rule's settings and plumbing. Every other attribute it reads must be in ``TEACH_COUNTERPARTS``
#: (``tests/test_run.py`` checks SAC's source against both, so that an SB3 release that renames one fails there).
SHARED_WITH_TEACH = ("_update_learning_rate", "_current_progress_remaining", "_vec_normalize_env", "logger", "policy",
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


@contextmanager
def teach_learner(model: CAIR) -> Iterator[None]:
    """Within this context, ``model``'s SAC attributes are Teach's (and vice versa), and train/ logs are train/teach_."""
    names = list(TEACH_COUNTERPARTS.items())
    missing = [name for pair in names for name in pair if not hasattr(model, name) and name not in SET_BY_ENT_COEF]
    if missing:  # a swap of a missing attribute would train Teach with Env's value, silently
        raise AttributeError(
            f"CAIR trains Teach with SAC's own train() by swapping attributes, and {missing} are missing: this "
            "stable-baselines3 release renamed them. Use stable-baselines3 2.9, or update TEACH_COUNTERPARTS."
        )

    def exchange() -> None:
        for env_name, teach_name in names:
            env_value, teach_value = getattr(model, env_name, None), getattr(model, teach_name, None)
            setattr(model, env_name, teach_value)
            setattr(model, teach_name, env_value)

    logger = model._logger
    exchange()
    model._logger = _PrefixedLogger(logger)  # type: ignore[assignment]
    try:
        yield
    finally:
        model._logger = logger
        exchange()


def setup_teach(model: CAIR) -> None:
    """Teach's counterparts of what ``SAC._setup_model`` sets up for Env (after it ran): learning-rate schedule,
    target entropy, batch-norm statistics, entropy coefficient, and its buffer (for feedback transitions)."""
    model.teach_lr_schedule = FloatSchedule(model.teach_learning_rate)
    for optimizer in (model.teach_actor.optimizer, model.teach_critic.optimizer):
        update_learning_rate(optimizer, model.teach_lr_schedule(1))
    model.teach_target_entropy = model.target_entropy
    model.teach_batch_norm_stats = get_parameters_by_name(model.teach_critic, ["running_"])
    model.teach_batch_norm_stats_target = get_parameters_by_name(model.teach_critic_target, ["running_"])
    model.teach_log_ent_coef, model.teach_ent_coef_optimizer, model.teach_ent_coef_tensor = entropy_coefficient(
        model.teach_ent_coef, model.device, model.teach_lr_schedule(1)
    )
    # the trust's factors as they were (a loaded model acts as the saved one did)
    model.policy.engagement_scale = model._engagement.factor if model._engagement is not None else 1.0
    model.policy.consistency_scale = model._consistency.scale if model._consistency is not None else 1.0
    if model.teach_buffer is None:
        buffer_class = buffer_class_for(model.observation_space, FeedbackReplayBuffer, DictFeedbackReplayBuffer)
        model.teach_buffer = buffer_class(
            model.teach_buffer_size,
            model.observation_space,
            model.action_space,
            device=model.device,
            n_envs=1,  # feedback transitions are stored one at a time
        )


def entropy_coefficient(
    ent_coef: str | float, device: th.device, learning_rate: float, name: str = "teach_ent_coef"
) -> tuple[th.Tensor | None, th.optim.Adam | None, th.Tensor | None]:
    """
    ``(log_ent_coef, its optimizer, ent_coef_tensor)`` for an entropy coefficient given as SAC takes ``ent_coef``
    (SAC sets up its own inline in ``SAC._setup_model``; ``tests/test_run.py`` checks that both agree): ``"auto"``
    or ``"auto_<init>"`` learns it (from 1.0 or ``<init>``), a number fixes it.
    """
    if isinstance(ent_coef, str) and ent_coef.startswith("auto"):
        init_value = float(ent_coef.split("_")[1]) if "_" in ent_coef else 1.0
        if not init_value > 0.0:
            raise ValueError(f"The initial value of {name} must be greater than 0, got {ent_coef!r}.")
        log_ent_coef = th.log(th.ones(1, device=device) * init_value).requires_grad_(True)
        return log_ent_coef, th.optim.Adam([log_ent_coef], lr=learning_rate), None
    try:
        value = float(ent_coef)
    except ValueError:
        raise ValueError(f"{name} must be 'auto', 'auto_<init>' or a float, got {ent_coef!r}.") from None
    return None, None, th.tensor(value, device=device)


class TeachSchedule:
    """
    How many gradient steps Teach does at each update: Env's count (``per_feedback=None``, the paper's), or
    ``per_feedback`` steps per feedback transition stored since Teach's last update, fractions carried over.
    """

    def __init__(self, per_feedback: float | None) -> None:
        self.per_feedback = per_feedback
        self.added = 0  # feedback transitions stored so far
        self.added_at_update: int | None = None  # ... when Teach's schedule last looked
        self.credit = 0.0

    def steps(self, gradient_steps: int) -> int:
        if self.per_feedback is None:
            return gradient_steps
        if self.added_at_update is None:  # Teach's first update: count feedback from now on
            self.added_at_update = self.added - 1
        new = self.added - self.added_at_update
        self.added_at_update = self.added
        self.credit += self.per_feedback * new
        steps = int(self.credit)
        self.credit -= steps
        return steps


def train_towards_buffer(
    model: CAIR, learner: str, coef: float, gradient_steps: int, batch_size: int, approved_only: bool
) -> None:
    """
    ``gradient_steps`` steps of a learner's actor on ``coef * mean|Q| * ||pi(s) - a||^2`` over batches from its
    buffer (``approved_only``: over their approved transitions, feedback +1), as TD3+BC's actor term. ``mean|Q|``
    (the learner's critic on that batch, not differentiated, at least 1) puts the term on the scale of SAC's actor
    loss whatever the discount is. ``learner``: ``"teach"`` (Teach's networks and buffer) or ``"env"``.
    """
    prefix = "teach_" if learner == "teach" else ""
    actor, critic = getattr(model, f"{prefix}actor"), getattr(model, f"{prefix}critic")
    buffer = model.teach_buffer if learner == "teach" else model.replay_buffer
    assert buffer is not None, "The replay buffer is not defined"
    losses = []
    for _ in range(gradient_steps):
        data = buffer.sample(batch_size, env=model._vec_normalize_env)
        chosen = data.rewards.flatten() > 0 if approved_only else th.ones_like(data.rewards.flatten(), dtype=th.bool)
        if not bool(chosen.any()):
            continue
        with th.no_grad():
            q_values = th.cat(critic(data.observations, data.actions), dim=1)
            scale = q_values.abs().mean().clamp_min(1.0)
        actions_pi = actor(data.observations, deterministic=True)
        squared_error = ((actions_pi - data.actions) ** 2).sum(dim=1)
        loss = coef * scale * squared_error[chosen].mean()
        actor.optimizer.zero_grad()
        loss.backward()
        actor.optimizer.step()
        losses.append(float(squared_error[chosen].mean().detach()))
    if losses:
        model.logger.record(f"train/{prefix}bc_loss", float(np.mean(losses)))


def train_towards_approved(model: CAIR, gradient_steps: int, batch_size: int) -> None:
    """
    ``teach_bc_coef``: after Teach's gradient steps, as many steps of Teach's actor on
    ``teach_bc_coef * mean|Q_teach| * ||pi_teach(s) - a||^2`` over the approved transitions (feedback +1) of a batch
    from Teach's buffer (:func:`train_towards_buffer`); with ``teach_bc_actions='taken'``, over all the batch's
    transitions, as :func:`train_towards_taken` for Env: Teach, too, learns from the blend's actions, not its own.
    """
    approved_only = model.teach_bc_actions == "approved"
    train_towards_buffer(model, "teach", model.teach_bc_coef, gradient_steps, batch_size, approved_only=approved_only)


def train_towards_taken(model: CAIR, gradient_steps: int, batch_size: int) -> None:
    """
    ``env_bc_coef``: after Env's gradient steps, as many steps of Env's actor on
    ``env_bc_coef * mean|Q_env| * ||pi_env(s) - a||^2`` over batches of Env's buffer (:func:`train_towards_buffer`).
    Env learns from transitions its own actor did not choose (the blend's, mostly Teach's): this keeps its actor,
    and so its critic's targets, near the actions the buffer holds, as offline RL's TD3+BC does.
    """
    train_towards_buffer(model, "env", model.env_bc_coef, gradient_steps, batch_size, approved_only=False)


def train_teach_conservative(model: CAIR, gradient_steps: int, batch_size: int) -> None:
    """
    ``teach_cql_coef``: after Teach's gradient steps, as many steps of Teach's twin critics on
    ``teach_cql_coef * mean_i(Q_i(s, a_pi) - Q_i(s, a))`` over batches from Teach's buffer, with ``a_pi`` sampled from
    Teach's actor (as SAC's targets bootstrap from it, not differentiated) and ``a`` the action the blend took: CQL's
    conservative term (Kumar et al. 2020) with Teach's policy as the distribution it pushes down, in place of
    CQL(H)'s log-sum-exp. Teach learns from the blend's actions and bootstraps from its own; the term keeps its
    critic from rating its actor's actions above the ones its data cover unless the TD targets hold them there.
    Its gradient does not grow with the critic's values, so its weight is on the scale of one step's feedback (1).
    These are steps of their own on the critic's optimizer, as :func:`train_towards_buffer`'s on the actor's (SAC's
    ``train``, which Teach's update reuses, has no place for a term in its loss). The mean gap is logged as
    ``train/teach_cql_gap``.
    """
    critic, actor, buffer = model.teach_critic, model.teach_actor, model.teach_buffer
    gaps = []
    for _ in range(gradient_steps):
        data = buffer.sample(batch_size, env=model._vec_normalize_env)
        with th.no_grad():
            actions_pi, _ = actor.action_log_prob(data.observations)
        q_pi = th.cat(critic(data.observations, actions_pi), dim=1)
        q_data = th.cat(critic(data.observations, data.actions), dim=1)
        gap = (q_pi - q_data).mean()
        critic.optimizer.zero_grad()
        (model.teach_cql_coef * gap).backward()
        critic.optimizer.step()
        gaps.append(float(gap.detach()))
    if gaps:
        model.logger.record("train/teach_cql_gap", float(np.mean(gaps)))


#: How sb3-cair 0.1 (before TeachSchedule and EngagementTrust) saved their state: the model's attribute -> the
#: object's attribute it became.
_LEGACY_SCHEDULE = {"_teach_added": "added", "_teach_added_at_update": "added_at_update", "_teach_update_credit": "credit"}
_LEGACY_ENGAGEMENT = {"_engagement_recent": "recent", "_engagement_recent_spoken": "recent_spoken",
                      "_engagement_steps": "steps", "_engagement_spoken": "spoken"}  # fmt: skip


def migrate_saved_state(model: CAIR, blend: dict[str, Any]) -> None:
    """
    After loading: move the state a model saved by an earlier version kept in attributes of its own into the objects
    that keep it now, so that a loaded model goes on where it was (its schedule of Teach updates, its engagement
    factor); then apply the blend settings ``blend`` (checked by ``pop_blend_settings``) to its policy.
    """
    for name in (*BLEND_SETTINGS, "trust"):  # written by older versions, which let these keywords into the instance
        model.__dict__.pop(name, None)  # dict ("trust": trust_measure's old name, which shadowed the method)
    if any(legacy in model.__dict__ for legacy in _LEGACY_SCHEDULE):
        model._teach_schedule = TeachSchedule(model.teach_updates_per_feedback)
        for legacy, kept in _LEGACY_SCHEDULE.items():
            if legacy in model.__dict__:
                setattr(model._teach_schedule, kept, model.__dict__.pop(legacy))
    if any(legacy in model.__dict__ for legacy in _LEGACY_ENGAGEMENT):
        state = {kept: model.__dict__.pop(legacy) for legacy, kept in _LEGACY_ENGAGEMENT.items() if legacy in model.__dict__}
        if model.engagement_window is not None:
            engagement = EngagementTrust(model.engagement_window)
            engagement.recent.extend(state.get("recent", ()))
            engagement.recent_spoken = int(state.get("recent_spoken", sum(engagement.recent)))
            engagement.steps, engagement.spoken = int(state.get("steps", 0)), int(state.get("spoken", 0))
            model._engagement = engagement
            model.policy.engagement_scale = engagement.factor
    for name, value in blend.items():
        setattr(model.policy, BLEND_SETTINGS[name][0], value)


def warn_handover_options(model: CAIR, off: dict[str, Any]) -> None:
    """Warn that a loaded model was trained with hand-over options (``off``: each one's value when off) that CAIR no
    longer applies in training, and say how to go on with them."""
    lost = [f"{k}={getattr(model, k)!r}" for k, value in off.items() if getattr(model, k, value) != value]
    if lost:
        warnings.warn(f"This model was trained with {', '.join(lost)}, which CAIR no longer applies in training: "
                      "load it with sb3_cair.experimental.HandoverCAIR to go on with them.", stacklevel=3)  # fmt: skip


#: what ``teach_bc_actions`` may be: the actions ``teach_bc_coef`` pulls Teach's actor towards
TEACH_BC_ACTIONS = ("approved", "taken")


def _term_weight(name: str, value: Any) -> float:
    """An optional term's weight as a float: a finite number >= 0 (0 turns the term off), else ``ValueError``."""
    try:
        weight = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0 (0 turns the term off), got {value!r}.") from None
    if not weight >= 0.0 or weight == float("inf"):
        raise ValueError(f"{name} must be a finite number >= 0 (0 turns the term off), got {value!r}.")
    return weight


def check_options(
    *,
    teach_learning_rate: Any,
    teach_buffer_size: Any,
    teach_gamma: Any,
    teach_ent_coef: Any,
    teach_bc_coef: Any,
    teach_updates_per_feedback: Any,
    teach_bc_actions: Any = "approved",
    teach_cql_coef: Any = 0.0,
    engagement_window: Any,
    consistency_prior: Any,
    env_bc_coef: Any = 0.0,
) -> dict[str, Any]:
    """Check CAIR's own arguments (each with what to pass instead); return them by name, numbers as numbers."""
    teach_bc_coef = _term_weight("teach_bc_coef", teach_bc_coef)
    env_bc_coef = _term_weight("env_bc_coef", env_bc_coef)
    teach_cql_coef = _term_weight("teach_cql_coef", teach_cql_coef)
    if teach_bc_actions not in TEACH_BC_ACTIONS:
        raise ValueError(
            f"teach_bc_actions must be one of {TEACH_BC_ACTIONS} (the actions teach_bc_coef pulls Teach's actor "
            f"towards: those the teacher approved, or all those the blend took), got {teach_bc_actions!r}."
        )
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
        isinstance(engagement_window, bool) or not isinstance(engagement_window, (int, np.integer)) or engagement_window < 1
    ):
        raise ValueError(
            f"engagement_window must be None (the paper's blend) or a positive number of steps, got {engagement_window!r}."
        )
    if consistency_prior is not None and (
        isinstance(consistency_prior, bool)
        or not isinstance(consistency_prior, (int, float, np.integer, np.floating))
        or not 0 < consistency_prior < float("inf")
    ):
        raise ValueError(
            "consistency_prior must be None (the paper's blend) or a positive number of virtual agreeing transitions "
            f"(the teacher's consistency starts at 1 with this weight), got {consistency_prior!r}."
        )
    return dict(
        teach_learning_rate=teach_learning_rate, teach_buffer_size=int(teach_buffer_size), teach_gamma=float(teach_gamma),
        teach_ent_coef=teach_ent_coef, teach_bc_coef=teach_bc_coef, teach_bc_actions=teach_bc_actions,
        teach_updates_per_feedback=teach_updates_per_feedback, env_bc_coef=env_bc_coef, teach_cql_coef=teach_cql_coef,
        engagement_window=None if engagement_window is None else int(engagement_window),
        consistency_prior=None if consistency_prior is None else float(consistency_prior),
    )  # fmt: skip


#: Teach's parts that SB3's pickle leaves out (its networks are in the policy's state dict; its buffer is saved apart)
TEACH_NOT_PICKLED = ("teach_actor", "teach_critic", "teach_critic_target", "teach_buffer", "teach_batch_norm_stats",
                     "teach_batch_norm_stats_target")  # fmt: skip


def init_teach_state(model: CAIR, options: dict[str, Any]) -> None:
    """CAIR's own options (from ``check_options``) on the model, and Teach's state before ``setup_teach`` builds
    its networks: the schedule of its updates, the optional trust factors, its entropy coefficient's slots."""
    for name, value in options.items():
        setattr(model, name, value)
    model._teach_schedule = TeachSchedule(model.teach_updates_per_feedback)
    window, prior = model.engagement_window, model.consistency_prior
    model._engagement = None if window is None else EngagementTrust(window)
    model._consistency = None if prior is None else TeacherConsistency(prior)
    model.teach_buffer = None  # type: ignore[assignment]
    model.teach_log_ent_coef = None
    model.teach_ent_coef_optimizer = None
    model.teach_ent_coef_tensor = None
    model._teach_n_updates = 0
