"""The options beyond the paper: squashed trust, the Q-filter, Teach pulled towards approved actions, Teach's update
schedule in proportion to its feedback, and the logged approval. Each is off by default (the paper's CAIR)."""

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from torch import nn

from sb3_cair import CAIR
from sb3_cair.cair.policies import cair_blend
from sb3_cair.experimental import HandoverCAIR
from sb3_cair.teachers.base import CallableTeacher
from tests.conftest import SMALL, InfoEnv, taught_pendulum


def test_defaults_are_the_papers():
    model = CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL)
    assert model.policy.trust_measure == "kl" and model.policy.trust_filter is None
    assert model.teach_bc_coef == 0.0 and model.teach_updates_per_feedback is None and model.env_bc_coef == 0.0
    assert model.teach_cql_coef == 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(trust_filter="critic"), "trust_filter"),
        (dict(teach_bc_coef=-0.1), "teach_bc_coef"),
        (dict(teach_bc_coef="much"), "teach_bc_coef"),
        (dict(teach_bc_coef=float("nan")), "teach_bc_coef"),
        (dict(teach_bc_coef=float("inf")), "teach_bc_coef"),
        (dict(env_bc_coef=-1.0), "env_bc_coef"),
        (dict(env_bc_coef="some"), "env_bc_coef"),
        (dict(env_bc_coef=float("nan")), "env_bc_coef"),
        (dict(teach_cql_coef=-0.5), "teach_cql_coef"),
        (dict(teach_cql_coef="lots"), "teach_cql_coef"),
        (dict(teach_cql_coef=float("inf")), "teach_cql_coef"),
        (dict(teach_bc_actions="all"), "teach_bc_actions"),
        (dict(teach_bc_actions=None), "teach_bc_actions"),
        (dict(teach_updates_per_feedback=0), "teach_updates_per_feedback"),
        (dict(teach_updates_per_feedback=-1), "teach_updates_per_feedback"),
        (dict(teach_updates_per_feedback="often"), "teach_updates_per_feedback"),
    ],
)
def test_bad_option_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, **kwargs)


def test_squashed_trust_matches_formula_and_ignores_agreeing_saturated_means():
    rng = np.random.default_rng(0)
    mu_env, mu_teach = rng.normal(size=(32, 3)), rng.normal(size=(32, 3))
    sigma = np.exp(rng.uniform(-2, 0.5, size=(32, 3)))
    mean, delta = cair_blend(th.as_tensor(mu_env), th.as_tensor(sigma), th.as_tensor(mu_teach), 0.8, "squashed")
    expected = np.minimum(np.tanh((np.tanh(mu_teach) - np.tanh(mu_env)) ** 2 / (2 * sigma**2)), 0.8)
    np.testing.assert_allclose(delta.numpy(), expected, rtol=1e-12)
    np.testing.assert_allclose(mean.numpy(), expected * mu_teach + (1 - expected) * mu_env, rtol=1e-12)
    # Both means deep in tanh's flat region (actions both ~ +1): the KL trusts fully, the squashed gap not.
    saturated_env, saturated_teach, small_sigma = th.tensor([[4.0]]), th.tensor([[7.0]]), th.tensor([[0.3]])
    assert cair_blend(saturated_env, small_sigma, saturated_teach, 0.9, "kl")[1].item() == pytest.approx(0.9)
    assert cair_blend(saturated_env, small_sigma, saturated_teach, 0.9, "squashed")[1].item() < 0.01


class _PreferCritic(nn.Module):
    """A stand-in Env critic whose Q grows (sign +1) or falls (sign -1) with the action's sum."""

    def __init__(self, sign: float):
        super().__init__()
        self.sign = sign

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)

    def forward(self, obs, actions):
        q = self.sign * actions.sum(dim=1, keepdim=True)
        return q, q + 1.0  # the filter takes the min of the twin critics


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_q_filter_follows_teach_only_where_env_critic_rates_it_higher(sign):
    env = taught_pendulum()
    model = HandoverCAIR("MlpPolicy", env, kappa=0.8, trust_filter="q", policy_kwargs=SMALL, seed=1)
    unfiltered = HandoverCAIR("MlpPolicy", env, kappa=0.8, policy_kwargs=SMALL, seed=1)
    unfiltered.policy.load_state_dict(model.policy.state_dict())
    with th.no_grad():
        for m in (model, unfiltered):
            m.teach_actor.mu.bias.fill_(1.5)  # Teach's action well above Env's everywhere
    model.policy.critic = _PreferCritic(sign)
    env.observation_space.seed(0)
    obs = np.stack([env.observation_space.sample() for _ in range(16)])
    obs_t, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        env_action = model.actor(obs_t, deterministic=True).numpy()
    trust = model.trust(obs)
    if sign > 0:  # Env's critic prefers the higher action, Teach's: the paper's trust is kept
        np.testing.assert_allclose(trust, unfiltered.trust(obs), rtol=1e-6)
        assert np.all(trust > 0.1)
        np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], unfiltered.predict(obs, deterministic=True)[0])
    else:  # Env's critic prefers its own action: no trust, Env's action
        assert np.all(trust == 0.0)
        np.testing.assert_allclose(model.predict(obs, deterministic=True)[0], 2.0 * env_action, atol=1e-6)  # bounds +-2


def test_trust_filter_survives_save_and_load(tmp_path):
    model = HandoverCAIR("MlpPolicy", taught_pendulum(), trust_filter="q", trust_measure="squashed", teach_bc_coef=0.4,
                         policy_kwargs=SMALL)  # fmt: skip
    model.save(tmp_path / "m")
    loaded = HandoverCAIR.load(tmp_path / "m")
    assert loaded.policy.trust_filter == "q" and loaded.policy.trust_measure == "squashed"
    assert loaded.teach_bc_coef == 0.4


def _teach_buffer_with(model, approved_action: float, n: int, rng):
    """Fill Teach's buffer: +1 for ``approved_action``, -1 for random other actions, in random states."""
    for i in range(n):
        obs = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        good = i % 2 == 0
        action = np.array([[approved_action]] if good else [[rng.uniform(-1, 0)]], dtype=np.float32)
        model.teach_buffer.add(obs, obs, action, np.array([1.0 if good else -1.0]), np.array([False]), [{}])


def test_bc_term_pulls_teach_towards_approved_actions_and_touches_nothing_else():
    one_dim = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    env = CallableTeacher(InfoEnv(info_fn=lambda t: {}, action_space=one_dim), lambda *a: 1)
    model = CAIR("MlpPolicy", env, batch_size=64, teach_bc_coef=1.0, policy_kwargs=SMALL, seed=0)
    model.set_logger(configure(None, [""]))
    _teach_buffer_with(model, 0.8, 512, np.random.default_rng(0))
    obs = np.random.default_rng(1).uniform(-1, 1, (32, 3)).astype(np.float32)
    obs_t, _ = model.policy.obs_to_tensor(obs)

    def teach_action():
        with th.no_grad():
            return model.teach_actor(obs_t, deterministic=True).numpy()

    others = {name: [p.clone() for p in getattr(model, name).parameters()] for name in ("actor", "critic", "teach_critic")}
    before = np.abs(teach_action() - 0.8).mean()
    model._train_teach_towards_approved(200, 64)
    after = np.abs(teach_action() - 0.8).mean()
    assert before > 0.3 and after < 0.1, (before, after)
    for name, params in others.items():
        assert all(th.equal(a, b) for a, b in zip(params, getattr(model, name).parameters(), strict=True)), name
    assert model.logger.name_to_value["train/teach_bc_loss"] < 0.05


def test_teach_bc_on_taken_actions_pulls_teach_towards_every_action_of_its_buffer(tmp_path):
    """teach_bc_actions='taken': Teach's actor moves towards all the actions of its buffer, approved or not (with
    'approved', the same buffer pulls it towards the approved ones only), and the setting is saved and loaded."""
    one_dim = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    env = CallableTeacher(InfoEnv(info_fn=lambda t: {}, action_space=one_dim), lambda *a: 1)
    obs = np.random.default_rng(1).uniform(-1, 1, (32, 3)).astype(np.float32)
    ends = {}
    for actions in ("approved", "taken"):
        model = HandoverCAIR("MlpPolicy", env, batch_size=64, teach_bc_coef=1.0, teach_bc_actions=actions, policy_kwargs=SMALL,
                     seed=0)  # fmt: skip
        model.set_logger(configure(None, [""]))
        # half approved at 0.8, half disapproved at uniform(-1, 0): the mean of all of them is about 0.15
        _teach_buffer_with(model, 0.8, 512, np.random.default_rng(0))
        critic = [p.clone() for p in model.teach_critic.parameters()]
        model._train_teach_towards_approved(300, 64)
        assert all(th.equal(a, b) for a, b in zip(critic, model.teach_critic.parameters(), strict=True))
        with th.no_grad():
            ends[actions] = float(model.teach_actor(model.policy.obs_to_tensor(obs)[0], deterministic=True).mean())
    assert abs(ends["approved"] - 0.8) < 0.1, ends
    assert abs(ends["taken"] - 0.15) < 0.15, ends
    model.save(tmp_path / "taken")
    assert HandoverCAIR.load(tmp_path / "taken").teach_bc_actions == "taken"


def test_env_bc_term_pulls_env_towards_the_buffers_actions_and_touches_nothing_else():
    """env_bc_coef: Env's actor moves towards the actions its buffer holds (all of them, whatever the feedback), and
    only Env's actor moves."""
    one_dim = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    env = CallableTeacher(InfoEnv(info_fn=lambda t: {}, action_space=one_dim), lambda *a: -1)
    model = HandoverCAIR("MlpPolicy", env, batch_size=64, env_bc_coef=1.0, policy_kwargs=SMALL, seed=0)
    model.set_logger(configure(None, [""]))
    rng = np.random.default_rng(0)
    for _ in range(512):  # the blend took -0.7 everywhere (Teach's advice, say), whatever Env's actor would
        obs = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        model.replay_buffer.add(obs, obs, np.array([[-0.7]], dtype=np.float32), np.array([0.0]), np.array([False]), [{}])
    obs_t, _ = model.policy.obs_to_tensor(rng.uniform(-1, 1, (32, 3)).astype(np.float32))

    def env_action():
        with th.no_grad():
            return model.actor(obs_t, deterministic=True).numpy()

    names = ("teach_actor", "critic", "teach_critic")
    others = {name: [p.clone() for p in getattr(model, name).parameters()] for name in names}
    before = np.abs(env_action() + 0.7).mean()
    model._train_env_towards_taken(200, 64)
    after = np.abs(env_action() + 0.7).mean()
    assert before > 0.3 and after < 0.1, (before, after)
    for name, params in others.items():
        assert all(th.equal(a, b) for a, b in zip(params, getattr(model, name).parameters(), strict=True)), name
    assert 0.0 < model.logger.name_to_value["train/bc_loss"] < before**2  # (the mean over the 200 steps)


@pytest.mark.parametrize(
    "option, value, logged, moved",
    [
        ("env_bc_coef", 0.5, "train/bc_loss", lambda m: m.actor.mu.weight),
        ("teach_cql_coef", 1.0, "train/teach_cql_gap", lambda m: m.teach_critic.qf0[0].weight),
    ],
)
def test_optional_term_off_changes_nothing_and_on_runs_in_training(tmp_path, option, value, logged, moved):
    def trained(cls=HandoverCAIR, **kwargs):
        model = cls("MlpPolicy", taught_pendulum(), learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0,
                    **kwargs)  # fmt: skip
        return model.learn(300)

    # HandoverCAIR with the option off trains as CAIR does, parameter for parameter
    default, off, on = trained(CAIR), trained(**{option: 0.0}), trained(**{option: value})
    for name, param in default.policy.state_dict().items():
        assert th.equal(param, off.policy.state_dict()[name]), name
    assert logged in on.logger.name_to_value and logged not in default.logger.name_to_value
    assert not th.equal(moved(on), moved(default))
    on.save(tmp_path / "m")
    assert getattr(HandoverCAIR.load(tmp_path / "m"), option) == value
    with pytest.warns(UserWarning, match=f"trained with {option}=.*HandoverCAIR"):
        CAIR.load(tmp_path / "m")  # CAIR would go on without the term: it says so


@pytest.mark.parametrize("option", ["trust_filter", "engagement_window", "consistency_prior", "env_bc_coef",
                                    "teach_bc_actions", "teach_cql_coef", "teach_proposal_target",
                                    "outcome_window"])  # fmt: skip
def test_the_options_that_lost_are_not_cairs(option):
    from sb3_cair.cair.cair import HANDOVER_OPTIONS

    with pytest.raises(TypeError, match=option):
        CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, **{option: HANDOVER_OPTIONS[option]})
    HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, **{option: HANDOVER_OPTIONS[option]})


def test_bc_term_runs_in_training():
    model = CAIR(
        "MlpPolicy", taught_pendulum(), learning_starts=100, batch_size=64, teach_bc_coef=0.4, policy_kwargs=SMALL, seed=0
    )
    model.learn(300)
    assert "train/teach_bc_loss" in model.logger.name_to_value


@pytest.mark.parametrize("ratio", [None, 1.0, 0.25])
def test_teach_updates_in_proportion_to_feedback(ratio):
    env = taught_pendulum(silent_every=3)  # speaks on two steps of three
    model = CAIR(
        "MlpPolicy", env, learning_starts=100, batch_size=64, teach_updates_per_feedback=ratio, policy_kwargs=SMALL, seed=0
    )
    model.learn(700)
    env_updates = model._n_updates
    assert env_updates == 600
    said = np.array(env.said)
    # Teach starts once its buffer holds a batch, at the first gradient step (after learning_starts).
    spoken_after = np.cumsum(said != 0)
    first = max(model.learning_starts, int(np.argmax(spoken_after >= model.batch_size)) + 1)
    if ratio is None:
        assert model._teach_n_updates == len(said) - first
    else:
        feedback_since = int((said[first - 1 :] != 0).sum())  # the feedback of the first update's step counts
        assert abs(model._teach_n_updates - ratio * feedback_since) <= 1, (model._teach_n_updates, feedback_since)


def test_approved_share_of_steps_is_logged(tmp_path):
    model = CAIR("MlpPolicy", taught_pendulum(silent_every=4), learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(600, log_interval=1)
    with open(tmp_path / "progress.csv") as f:
        last = list(csv.DictReader(f))[-1]
    keys = ("approved_frac", "feedback_rate", "feedback_positive_frac")
    approved, rate, positive = (float(last[f"rollout/{k}"]) for k in keys)
    assert approved == pytest.approx(rate * positive, rel=1e-6)
    assert 0.0 < approved < rate


def test_conservative_term_lowers_teachs_critic_on_its_actors_actions_below_the_buffers_and_touches_nothing_else():
    """teach_cql_coef: Teach's critic comes to rate its actor's (sampled) actions below the actions its buffer holds,
    by steps on its critic only."""
    one_dim = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    env = CallableTeacher(InfoEnv(info_fn=lambda t: {}, action_space=one_dim), lambda *a: -1)
    model = HandoverCAIR("MlpPolicy", env, batch_size=64, teach_cql_coef=1.0, policy_kwargs=SMALL, seed=0)
    model.set_logger(configure(None, [""]))
    rng = np.random.default_rng(0)
    for _ in range(512):  # the blend took 0.9 everywhere, far from Teach's untrained actor (about 0)
        obs = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        model.teach_buffer.add(obs, obs, np.array([[0.9]], dtype=np.float32), np.array([-1.0]), np.array([False]), [{}])
    obs_t, _ = model.policy.obs_to_tensor(rng.uniform(-1, 1, (64, 3)).astype(np.float32))

    def gap():
        with th.no_grad():
            own = th.cat(model.teach_critic(obs_t, model.teach_actor(obs_t, deterministic=True)), dim=1)
            taken = th.cat(model.teach_critic(obs_t, th.full((64, 1), 0.9)), dim=1)
            return float((own - taken).mean())

    names = ("teach_actor", "actor", "critic")
    others = {name: [p.clone() for p in getattr(model, name).parameters()] for name in names}
    before = gap()
    model._train_teach_conservative(100, 64)
    after = gap()
    assert abs(before) < 0.5 and after < before - 1.0, (before, after)
    for name, params in others.items():
        assert all(th.equal(a, b) for a, b in zip(params, getattr(model, name).parameters(), strict=True)), name
    assert model.logger.name_to_value["train/teach_cql_gap"] < 0.0
