"""
CAIR policies: SAC's policy plus a second actor-critic (Teach), and the trust blend that acts from both.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import torch as th
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import Actor, SACPolicy

from sb3_cair.common.critics import layer_norm_critic

#: The trust measures :func:`cair_blend` knows.
TRUST_OPTIONS = ("kl", "reference", "squashed")
#: The filters :class:`CAIRPolicy` can apply to the trust (None: none, the paper's CAIR).
TRUST_FILTERS = (None, "q", "soft_q")
#: Which of CAIR's policies acts (:meth:`CAIRPolicy.acting_as`): the blend (CAIR's), Env's actor alone, Teach's alone.
ACTING_POLICIES = ("blend", "env", "teach")


def validate_kappa(kappa: Any) -> float:
    """Return ``kappa`` as a float, or raise ``ValueError`` if it is not a number in [0, 1]."""
    try:
        value = float(kappa)
    except (TypeError, ValueError):
        raise ValueError(f"kappa must be a number in [0, 1] (the maximum trust in the teacher), got {kappa!r}.") from None
    if not 0.0 <= value <= 1.0:  # also False for NaN
        raise ValueError(f"kappa must be in [0, 1] (the maximum trust in the teacher), got {kappa!r}.")
    return value


def validate_trust_measure(trust_measure: Any) -> str:
    """Return ``trust_measure`` if it is one of :data:`TRUST_OPTIONS`, else raise ``ValueError``."""
    if trust_measure not in TRUST_OPTIONS:
        raise ValueError(f"trust_measure must be one of {TRUST_OPTIONS}, got {trust_measure!r}.")
    return trust_measure


#: the old name of ``trust_measure`` (constructor, ``CAIR.load`` and policy keywords), accepted with a warning
OLD_TRUST_MEASURE = "trust"


def renamed_trust_measure(given: dict[str, Any], where: str) -> None:
    """Move ``trust`` (the old name of the measure) in ``given`` to ``trust_measure``, with a ``FutureWarning``; both,
    with different values, is a ``ValueError``."""
    if OLD_TRUST_MEASURE not in given:
        return
    old = given.pop(OLD_TRUST_MEASURE)
    if old is None:
        return
    if given.get("trust_measure") not in (None, old):
        raise ValueError(f"{where} got trust={old!r} and trust_measure={given['trust_measure']!r}: give trust_measure only.")
    warnings.warn(f"{where}: trust is renamed trust_measure (how the trust is measured); trust={old!r} works for one "
                  "more release.", FutureWarning, stacklevel=3)  # fmt: skip
    given["trust_measure"] = old


def validate_trust_filter(trust_filter: Any) -> str | None:
    """Return ``trust_filter`` if it is one of :data:`TRUST_FILTERS`, else raise ``ValueError``."""
    if trust_filter not in TRUST_FILTERS:
        raise ValueError(
            f"trust_filter must be one of {TRUST_FILTERS} (None: the paper's blend; 'q': follow Teach only where "
            f"Env's critic rates Teach's action at least as high as its own; 'soft_q': scale the trust by how "
            f"surely it does), got {trust_filter!r}."
        )
    return trust_filter


def twin_advantage(
    critic: ContinuousCritic, observation: PyTorchObs, action: th.Tensor, reference: th.Tensor
) -> tuple[th.Tensor, th.Tensor]:
    """
    How a twin critic rates ``action`` against ``reference`` in each state, and how sure it is: the advantage
    ``min Q(s, action) - min Q(s, reference)`` and the twins' mean spread at the two actions (``max Q - min Q``),
    each of shape (batch, 1), without gradients. The soft Q-filter and the teacher's consistency both read them.
    """
    with th.no_grad():
        q = th.cat(critic(observation, action), dim=1)
        q_reference = th.cat(critic(observation, reference), dim=1)
        advantage = q.min(dim=1, keepdim=True).values - q_reference.min(dim=1, keepdim=True).values
        spread = q.max(dim=1, keepdim=True).values - q.min(dim=1, keepdim=True).values
        spread_reference = q_reference.max(dim=1, keepdim=True).values - q_reference.min(dim=1, keepdim=True).values
        return advantage, 0.5 * (spread_reference + spread)


#: The blend's settings, kept by the policy: CAIR's argument name -> (the policy's attribute, its validator).
#: ``CAIR.load`` applies them to the policy instead of SB3's attribute update; ``save`` writes the policy's values.
BLEND_SETTINGS = {
    "kappa": ("kappa", validate_kappa),
    "trust_measure": ("trust_measure", validate_trust_measure),
    "trust_filter": ("trust_filter", validate_trust_filter),
}


def trust_measure_of(trust_measure: str, trust: str | None, where: str) -> str:
    """The measure an algorithm, policy or function was given: ``trust_measure``, or ``trust`` (its old name, with a
    ``FutureWarning``) where only that was given; both, differently, is a ``ValueError`` (``renamed_trust_measure``)."""
    given = {"trust": trust, "trust_measure": None if trust_measure == "kl" else trust_measure}
    renamed_trust_measure(given, where)
    return given["trust_measure"] or "kl"


def blend_policy_kwargs(
    algo: str, policy_kwargs: dict[str, Any] | None, kappa: Any, trust_measure: Any, trust: Any, trust_filter: Any
) -> dict[str, Any]:
    """``policy_kwargs`` with the blend's settings (an algorithm's arguments) added, validated: ``trust``, the old name
    of ``trust_measure``, moved with a warning (there and in ``policy_kwargs``); a setting given both ways with
    different values is refused (``merge_policy_options``)."""
    from sb3_cair.common.collect import merge_policy_options

    blend = dict(kappa=kappa, trust_measure=trust_measure_of(trust_measure, trust, algo), trust_filter=trust_filter)
    given = dict(policy_kwargs or {})
    renamed_trust_measure(given, f"{algo}'s policy_kwargs")
    merged = merge_policy_options(algo, given, blend)
    merged.update({name: BLEND_SETTINGS[name][1](value) for name, value in blend.items()})
    return merged


def pop_blend_settings(*sources: dict[str, Any]) -> dict[str, Any]:
    """Take the blend's settings out of ``sources`` (``CAIR.load``'s ``custom_objects`` and keywords), validated;
    the same setting given twice with different values is refused."""
    blend: dict[str, Any] = {}
    for source in sources:
        renamed_trust_measure(source, "CAIR.load")
        for name in BLEND_SETTINGS:
            if name in source:
                value = source.pop(name)
                if name in blend and blend[name] != value:
                    raise ValueError(f"CAIR.load got two values for {name}: {blend[name]!r} and {value!r}.")
                blend[name] = value
    return {name: BLEND_SETTINGS[name][1](value) for name, value in blend.items()}


def cair_blend(
    mean_env: th.Tensor,
    std_env: th.Tensor,
    mean_teach: th.Tensor,
    kappa: float,
    trust_measure: str = "kl",
    trust_scale: th.Tensor | float | None = None,
    *,
    trust: str | None = None,
) -> tuple[th.Tensor, th.Tensor]:
    """
    The CAIR blend of the Env and Teach policies, per action dimension ``i``::

        KL_i    = (mu_teach_i - mu_env_i)^2 / (2 sigma_env_i^2)      # trust_measure="kl"
        KL_i    = (mu_teach_i - mu_env_i)^2 / (2 sigma_env_i)        # trust_measure="reference"
        KL_i    = (tanh(mu_teach_i) - tanh(mu_env_i))^2 / (2 sigma_env_i^2)   # trust_measure="squashed"
        delta_i = min(max(tanh(KL_i), 0), kappa) * scale            # scale = trust_scale, 1 by default
        mu_i    = delta_i mu_teach_i + (1 - delta_i) mu_env_i

    and the acting distribution is ``Normal(mu, sigma_env)`` (squashed by ``tanh`` as in SAC).
    ``KL_i`` with ``trust_measure="kl"`` is the exact KL divergence between ``N(mu_teach_i, sigma_env_i)`` and
    ``N(mu_env_i, sigma_env_i)``, as written in the paper. ``trust_measure="reference"`` reproduces the
    authors' research code, which divides by ``sigma`` instead of ``sigma^2`` and clamps ``sigma`` to
    ``[1e-6, 1]``; since ``sigma <= 1`` there, it trusts the teacher less than the exact KL for the same
    gap. ``trust_measure="squashed"`` (not in the paper) measures the gap between the actions the two means stand for
    (after ``tanh``), so that two means deep in ``tanh``'s flat region, whose actions agree at the bound,
    are not counted as a large disagreement. The means are the pre-squash means
    (``Actor.get_action_dist_params``).

    With ``kappa == 0`` the Env mean is returned unchanged (bit for bit) and the trust is zero.

    :param mean_env: Env actor's pre-squash mean, shape (batch, action_dim)
    :param std_env: Env actor's standard deviation, same shape
    :param mean_teach: Teach actor's pre-squash mean, same shape
    :param kappa: the maximum trust, in [0, 1]
    :param trust_measure: ``"kl"``, ``"reference"`` or ``"squashed"``
    :param trust_scale: what hands control back to Env (not in the paper): a factor in [0, 1] on the trust, a
        number or a tensor that broadcasts to (batch, action_dim) (e.g. (batch, 1) per state); ``None`` is 1
    :param trust: the old name of ``trust_measure`` (a ``FutureWarning``; one more release)
    :return: the blended mean and the per-dimension trust ``delta``
    """
    if trust is not None:
        trust_measure = trust_measure_of(trust_measure, trust, "cair_blend")
    if kappa == 0.0:
        return mean_env, th.zeros_like(mean_env)
    squared_gap = (mean_teach - mean_env) ** 2
    if trust_measure == "kl":
        # The floor only avoids 0/0 for a degenerate std; it changes no finite result of the formula.
        divergence = squared_gap / (2.0 * std_env**2).clamp_min(th.finfo(std_env.dtype).tiny)
    elif trust_measure == "reference":
        divergence = squared_gap / (2.0 * std_env.clamp(1e-6, 1.0))
    elif trust_measure == "squashed":
        squashed_gap = (th.tanh(mean_teach) - th.tanh(mean_env)) ** 2
        divergence = squashed_gap / (2.0 * std_env**2).clamp_min(th.finfo(std_env.dtype).tiny)
    else:
        raise ValueError(f"trust_measure must be one of {TRUST_OPTIONS}, got {trust_measure!r}.")
    delta = th.clamp(th.tanh(divergence), min=0.0, max=kappa)
    if trust_scale is not None:
        delta = delta * th.clamp(th.as_tensor(trust_scale, dtype=delta.dtype, device=delta.device), 0.0, 1.0)
    return delta * mean_teach + (1.0 - delta) * mean_env, delta


class CAIRPolicy(SACPolicy):
    """
    Policy class for CAIR: SAC's actor and critic (the Env learner), a second actor and critic of the same
    classes (the Teach learner, ``teach_actor``, ``teach_critic``, ``teach_critic_target``), and the blend
    :func:`cair_blend` that acts from both.

    It takes every argument of :class:`~stable_baselines3.sac.policies.SACPolicy` plus:

    :param kappa: the maximum trust put in the Teach policy, in [0, 1]; 0 acts exactly as the Env actor
    :param trust_measure: how the trust is measured: ``"kl"`` (the paper's formula), ``"reference"``
        (the authors' research code) or ``"squashed"`` (the gap between squashed means); see :func:`cair_blend`
        (``trust``, its old name, works for one more release with a ``FutureWarning``)
    :param trust_filter: ``None`` (the paper's blend) or ``"q"``: a Q-filter (Nair et al. 2018) that sets the
        trust of a state to 0 wherever Env's critic rates Teach's (deterministic) action below Env's own,
        ``min_j Q_env_j(s, tanh(mu_teach)) < min_j Q_env_j(s, tanh(mu_env))``, so that CAIR follows the teacher
        only where Env does not know better; or ``"soft_q"`` (not in the paper): the trust is scaled by
        ``min(1, 2 sigmoid((Q(s, a_teach) - Q(s, a_env)) / tau))`` with ``Q`` the lower of Env's twin critics and
        ``tau`` their disagreement at the two actions (mean of ``|Q_1 - Q_2|``): a critic that is unsure, or flat
        (an untrained one), leaves the paper's blend; a confident one that rates Teach's action lower hands
        control back to Env
    :param critic_layer_norm: ``LayerNorm`` after each hidden layer of both learners' critics (RLPD; see
        :mod:`sb3_cair.common.critics`), so that a critic trained on actions another policy chose cannot extrapolate
        without bound to its own actor's; ``False`` (default): SB3's critic
    """

    teach_actor: Actor
    teach_critic: ContinuousCritic
    teach_critic_target: ContinuousCritic

    def __init__(
        self,
        *args: Any,
        kappa: float = 0.9,
        trust_measure: str = "kl",
        trust_filter: str | None = None,
        critic_layer_norm: bool = False,
        **kwargs: Any,
    ):
        trust_measure = trust_measure_of(trust_measure, kwargs.pop("trust", None), "CAIRPolicy")
        if not isinstance(critic_layer_norm, bool):
            raise ValueError(f"critic_layer_norm must be True or False, got {critic_layer_norm!r}.")
        self.critic_layer_norm = critic_layer_norm
        #: Which policy ``predict`` acts from: ``"blend"`` (CAIR's), ``"env"`` or ``"teach"`` (see ``acting_as``).
        self.acting = "blend"
        #: Per environment of a batch, whether Env's actor acts alone there (a bool tensor of shape (n_envs, 1)), set
        #: by CAIR while it collects (``env_episode_share``); None: the blend acts everywhere.
        self.env_acts: th.Tensor | None = None
        self._kappa = validate_kappa(kappa)
        self._trust = validate_trust_measure(trust_measure)
        self._trust_filter = validate_trust_filter(trust_filter)
        #: The per-dimension trust computed by the last ``predict`` (detached), or None; read by CAIR's logging.
        self.last_trust: th.Tensor | None = None
        #: A factor in [0, 1] on every state's trust, set by the algorithm (CAIR's ``engagement_window``); 1: none.
        self.engagement_scale = 1.0
        #: The same from the teacher's consistency with Env's critic (CAIR's ``consistency_prior``); 1: none.
        self.consistency_scale = 1.0
        #: The same from the outcomes of Env's own training episodes against the blend's (``outcome_window``); 1: none.
        self.outcome_scale = 1.0
        super().__init__(*args, **kwargs)

    @property
    def kappa(self) -> float:
        """The maximum trust put in the Teach policy."""
        return self._kappa

    @kappa.setter
    def kappa(self, value: float) -> None:
        self._kappa = validate_kappa(value)

    @property
    def trust_measure(self) -> str:
        """``"kl"`` or ``"reference"``, see :func:`cair_blend`."""
        return self._trust

    @trust_measure.setter
    def trust_measure(self, value: str) -> None:
        self._trust = validate_trust_measure(value)

    @property
    def trust_filter(self) -> str | None:
        """``None`` or ``"q"``, see the class docstring."""
        return self._trust_filter

    @trust_filter.setter
    def trust_filter(self, value: str | None) -> None:
        self._trust_filter = validate_trust_filter(value)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        # Teach learner: same classes and sizes as the Env learner, its own features extractors.
        # Its optimizers start at the Env learning rate; CAIR sets Teach's own rate right after.
        self.teach_actor = self.make_actor()
        self.teach_actor.optimizer = self.optimizer_class(
            self.teach_actor.parameters(),
            lr=lr_schedule(1),
            **self.optimizer_kwargs,  # type: ignore[call-arg]
        )
        if self.share_features_extractor:
            self.teach_critic = self.make_critic(features_extractor=self.teach_actor.features_extractor)
            critic_parameters = [p for name, p in self.teach_critic.named_parameters() if "features_extractor" not in name]
        else:
            self.teach_critic = self.make_critic(features_extractor=None)
            critic_parameters = list(self.teach_critic.parameters())
        self.teach_critic_target = self.make_critic(features_extractor=None)
        self.teach_critic_target.load_state_dict(self.teach_critic.state_dict())
        self.teach_critic.optimizer = self.optimizer_class(
            critic_parameters,
            lr=lr_schedule(1),
            **self.optimizer_kwargs,  # type: ignore[call-arg]
        )
        self.teach_critic_target.set_training_mode(False)

    def make_critic(self, features_extractor: Any = None) -> ContinuousCritic:
        if not self.critic_layer_norm:
            return super().make_critic(features_extractor)
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return layer_norm_critic(critic_kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(kappa=self._kappa, trust_measure=self._trust, trust_filter=self._trust_filter)
        if self.critic_layer_norm:  # (absent otherwise, so that models saved before it load)
            data.update(critic_layer_norm=True)
        return data

    @contextmanager
    def acting_as(self, learner: str) -> Iterator[None]:
        """
        Within this context, ``predict`` (and so ``model.predict`` and SB3's ``evaluate_policy``) acts from one
        learner: ``"env"``, Env's actor alone (SAC's distribution: its mean and std), ``"teach"``, Teach's actor
        alone, or ``"blend"``, CAIR's. Evaluations read each learner's policy this way.
        """
        if learner not in ACTING_POLICIES:
            raise ValueError(f"learner must be one of {ACTING_POLICIES}, got {learner!r}.")
        before, self.acting = self.acting, learner
        try:
            yield
        finally:
            self.acting = before

    def reset_noise(self, batch_size: int = 1) -> None:
        """Sample new gSDE exploration matrices for both learners' actors (gSDE only)."""
        super().reset_noise(batch_size=batch_size)
        self.teach_actor.reset_noise(batch_size=batch_size)

    def set_training_mode(self, mode: bool) -> None:
        super().set_training_mode(mode)
        self.teach_actor.set_training_mode(mode)
        self.teach_critic.set_training_mode(mode)

    def blended_distribution(self, observation: PyTorchObs) -> tuple[Distribution, th.Tensor]:
        """
        The acting distribution for a batch of observations: Env's std, the blended mean.

        :return: the (squashed) distribution and the per-dimension trust ``delta``
        """
        mean_env, log_std, kwargs = self.actor.get_action_dist_params(observation)
        distribution = self.actor.action_dist.proba_distribution(mean_env, log_std, **kwargs)
        if self._kappa == 0.0:
            return distribution, th.zeros_like(mean_env)
        std_env = distribution.distribution.stddev  # type: ignore[union-attr]
        mean_teach, _, _ = self.teach_actor.get_action_dist_params(observation)
        scale: th.Tensor | float | None = None
        if self._trust_filter == "q":
            mean_teach = self._q_filtered(observation, mean_env, mean_teach)
        elif self._trust_filter == "soft_q":
            scale = self._soft_q_scale(observation, mean_env, mean_teach)
        factor = self.engagement_scale * self.consistency_scale * self.outcome_scale
        if factor != 1.0:
            scale = factor if scale is None else scale * factor
        if self.env_acts is not None:  # Env's actor alone in these environments (trust 0 gives Env's mean exactly)
            env_alone = (~self.env_acts).to(mean_env.dtype)
            scale = env_alone if scale is None else scale * env_alone
        mean, delta = cair_blend(mean_env, std_env, mean_teach, self._kappa, self._trust, trust_scale=scale)
        return self.actor.action_dist.proba_distribution(mean, log_std, **kwargs), delta

    def _soft_q_scale(self, observation: PyTorchObs, mean_env: th.Tensor, mean_teach: th.Tensor) -> th.Tensor:
        """Per state, ``min(1, 2 sigmoid((Q(s, a_teach) - Q(s, a_env)) / tau))`` (see the class docstring)."""
        advantage, spread = twin_advantage(self.critic, observation, th.tanh(mean_teach), th.tanh(mean_env))
        return th.clamp(2.0 * th.sigmoid(advantage / spread.clamp_min(1e-6)), max=1.0)

    def _q_filtered(self, observation: PyTorchObs, mean_env: th.Tensor, mean_teach: th.Tensor) -> th.Tensor:
        """Teach's mean where Env's critic rates Teach's action at least as high as Env's, else Env's (trust 0)."""
        with th.no_grad():
            q_env = th.cat(self.critic(observation, th.tanh(mean_env)), dim=1).min(dim=1, keepdim=True).values
            q_teach = th.cat(self.critic(observation, th.tanh(mean_teach)), dim=1).min(dim=1, keepdim=True).values
        return th.where(q_teach >= q_env, mean_teach, mean_env)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        if self.acting != "blend":
            actor = self.actor if self.acting == "env" else self.teach_actor
            self.last_trust = None
            return actor(observation, deterministic=deterministic)
        distribution, delta = self.blended_distribution(observation)
        self.last_trust = delta.detach()
        return distribution.get_actions(deterministic=deterministic)

    def trust(self, observation: PyTorchObs) -> th.Tensor:
        """The per-dimension trust ``delta`` in the teacher for a batch of observations, shape (batch, action_dim)."""
        with th.no_grad():
            return self.blended_distribution(observation)[1]


class ExportableBlend(th.nn.Module):
    """
    CAIR's deterministic action as a plain ``torch.nn.Module`` (observation tensor in, action in [-1, 1] out),
    for ``torch.onnx.export`` or ``torch.jit.trace``. Exporting ``model.actor``, as SB3's export recipe does
    for SAC, gives the Env learner's action alone, not CAIR's blend.

    The observation must be preprocessed as the policy expects (SB3's ``obs_to_tensor``: flattened Box
    observations need nothing); rescale the output to the env's bounds with ``policy.unscale_action``.

    :param policy: a CAIR policy (``model.policy``); its blend settings at export time are baked in
    """

    def __init__(self, policy: CAIRPolicy):
        super().__init__()
        self.policy = policy

    def forward(self, observation: th.Tensor) -> th.Tensor:
        distribution, _ = self.policy.blended_distribution(observation)
        return distribution.get_actions(deterministic=True)


MlpPolicy = CAIRPolicy


class CnnPolicy(CAIRPolicy):
    """:class:`CAIRPolicy` with SB3's ``NatureCNN`` features extractor by default (image observations)."""

    def __init__(self, *args: Any, features_extractor_class: type = NatureCNN, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)


class MultiInputPolicy(CAIRPolicy):
    """:class:`CAIRPolicy` with SB3's ``CombinedExtractor`` by default (``Dict`` observations)."""

    def __init__(self, *args: Any, features_extractor_class: type = CombinedExtractor, **kwargs: Any):
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)
