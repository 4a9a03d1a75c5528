"""The trust blend: against an independent numpy computation of the paper's formula."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_cair import CAIR
from sb3_cair.cair.policies import cair_blend
from sb3_cair.experimental import HandoverCAIR
from tests.conftest import SMALL, taught_pendulum


def numpy_blend(mu_env, sigma, mu_teach, kappa, trust):
    if trust == "kl":
        kl = (mu_teach - mu_env) ** 2 / (2 * sigma**2)
    else:
        kl = (mu_teach - mu_env) ** 2 / (2 * np.clip(sigma, 1e-6, 1.0))
    delta = np.minimum(np.maximum(np.tanh(kl), 0.0), kappa)
    return delta * mu_teach + (1 - delta) * mu_env, delta


@pytest.mark.parametrize("trust", ["kl", "reference"])
@pytest.mark.parametrize("kappa", [0.0, 0.3, 0.9, 1.0])
def test_blend_matches_formula(trust, kappa):
    rng = np.random.default_rng(0)
    mu_env = rng.normal(size=(64, 4))
    mu_teach = mu_env + rng.normal(scale=0.5, size=(64, 4))
    mu_teach[:8] = mu_env[:8]  # no gap: no trust
    sigma = np.exp(rng.uniform(-3, 1, size=(64, 4)))  # some sigma > 1, where the reference clamps
    mean, delta = cair_blend(th.as_tensor(mu_env), th.as_tensor(sigma), th.as_tensor(mu_teach), kappa, trust)
    expected_mean, expected_delta = numpy_blend(mu_env, sigma, mu_teach, kappa, trust)
    np.testing.assert_allclose(delta.numpy(), expected_delta, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mean.numpy(), expected_mean, rtol=1e-12, atol=1e-12)
    assert delta.max() <= kappa
    assert np.all(delta.numpy()[:8] == 0.0)


def test_kappa_caps_trust_and_options_differ():
    mu_env, mu_teach, sigma = th.zeros(1, 2), th.tensor([[2.0, 0.05]]), th.tensor([[0.5, 0.5]])
    _, delta_kl = cair_blend(mu_env, sigma, mu_teach, 0.7, "kl")
    _, delta_ref = cair_blend(mu_env, sigma, mu_teach, 0.7, "reference")
    assert delta_kl[0, 0] == pytest.approx(0.7)  # a big gap is capped by kappa
    # small gap: exact KL 0.005 vs reference 0.0025 (divides by sigma = 0.5, not 0.25)
    assert delta_kl[0, 1] == pytest.approx(np.tanh(0.05**2 / (2 * 0.25)))
    assert delta_ref[0, 1] == pytest.approx(np.tanh(0.05**2 / (2 * 0.5)))
    assert delta_ref[0, 1] < delta_kl[0, 1]


def test_kappa_zero_returns_env_mean_bit_for_bit():
    mu_env = th.tensor([[-0.0, 1e-30, 3.0]])
    mean, delta = cair_blend(mu_env, th.ones(1, 3), th.full((1, 3), 5.0), 0.0)
    assert mean is mu_env and th.all(delta == 0)


def _policy_pieces(model, obs):
    obs_t, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        mean_env, log_std, _ = model.actor.get_action_dist_params(obs_t)
        mean_teach, _, _ = model.teach_actor.get_action_dist_params(obs_t)
    return mean_env.numpy(), np.exp(log_std.numpy()), mean_teach.numpy()


@pytest.mark.parametrize("trust", ["kl", "reference"])
def test_predict_and_trust_use_the_blend(trust):
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, kappa=0.8, trust_measure=trust, policy_kwargs=SMALL, seed=1)
    # Make the two actors disagree a lot (fresh networks are nearly identical in output scale).
    with th.no_grad():
        model.teach_actor.mu.bias.fill_(1.5)
    obs = np.stack([env.observation_space.sample() for _ in range(16)])
    mu_env, sigma, mu_teach = _policy_pieces(model, obs)
    expected_mean, expected_delta = numpy_blend(mu_env, sigma, mu_teach, 0.8, trust)
    np.testing.assert_allclose(model.trust(obs), expected_delta, rtol=1e-5, atol=1e-6)
    assert model.trust(obs).shape == (16, 1)
    assert model.trust(obs[0]).shape == (1, 1)
    action, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(action, 2.0 * np.tanh(expected_mean), rtol=1e-5, atol=1e-5)  # bounds are [-2, 2]


def test_kappa_zero_acts_exactly_as_env_actor():
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, kappa=0.0, policy_kwargs=SMALL, seed=2)
    with th.no_grad():
        model.teach_actor.mu.bias.fill_(1.5)
    obs = np.stack([env.observation_space.sample() for _ in range(16)])
    obs_t, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        expected = model.actor(obs_t, deterministic=True).numpy()
        th.manual_seed(7)
        expected_stochastic = model.actor(obs_t, deterministic=False).numpy()
        th.manual_seed(7)
        stochastic = model.policy._predict(obs_t, deterministic=False).numpy()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], model.policy.unscale_action(expected))
    np.testing.assert_array_equal(stochastic, expected_stochastic)
    assert np.all(model.trust(obs) == 0)


def test_sampled_actions_follow_blended_gaussian():
    """Stochastic actions: atanh(action) ~ Normal(mu_blend, sigma_env)."""
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, kappa=0.9, policy_kwargs=SMALL, seed=3)
    with th.no_grad():
        model.teach_actor.mu.bias.fill_(0.8)
    obs = np.repeat(env.observation_space.sample()[None], 4000, axis=0)
    mu_env, sigma, mu_teach = _policy_pieces(model, obs[:1])
    expected_mean, _ = numpy_blend(mu_env, sigma, mu_teach, 0.9, "kl")
    th.manual_seed(0)
    actions = model.policy.scale_action(model.predict(obs, deterministic=False)[0])
    pre = np.arctanh(np.clip(actions, -1 + 1e-6, 1 - 1e-6))
    assert abs(pre.mean() - expected_mean[0, 0]) < 4 * sigma[0, 0] / np.sqrt(len(obs))
    assert pre.std() == pytest.approx(sigma[0, 0], rel=0.1)


def test_kappa_property_round_trips_to_policy():
    model = CAIR("MlpPolicy", taught_pendulum(), kappa=0.5, policy_kwargs=SMALL)
    assert model.kappa == 0.5 == model.policy.kappa
    model.kappa = 0.2
    assert model.policy.kappa == 0.2 and model.policy_kwargs["kappa"] == 0.2
    with pytest.raises(ValueError, match="kappa"):
        model.kappa = 1.5
    assert model.policy.kappa == 0.2
    assert isinstance(model.policy.teach_actor, type(model.policy.actor))


def test_gym_space_checks_unchanged():
    # CAIR keeps SAC's actions in the env's bounds
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, policy_kwargs=SMALL, seed=0)
    obs = np.stack([env.observation_space.sample() for _ in range(32)])
    actions, _ = model.predict(obs)
    assert isinstance(env.action_space, gym.spaces.Box)
    assert np.all(actions <= 2.0) and np.all(actions >= -2.0)


# ------------------------------------------------------------------ handing control back to Env (not in the paper)


def test_trust_scale_multiplies_the_trust_and_one_is_the_papers_blend():
    rng = np.random.default_rng(1)
    mu_env, mu_teach = th.as_tensor(rng.normal(size=(16, 3))), th.as_tensor(rng.normal(size=(16, 3)))
    sigma = th.as_tensor(np.exp(rng.uniform(-2, 0, size=(16, 3))))
    paper_mean, paper_delta = cair_blend(mu_env, sigma, mu_teach, 0.9, "kl")
    for scale in (1.0, th.ones(16, 1)):
        mean, delta = cair_blend(mu_env, sigma, mu_teach, 0.9, "kl", trust_scale=scale)
        assert th.equal(mean, paper_mean) and th.equal(delta, paper_delta)
    mean, delta = cair_blend(mu_env, sigma, mu_teach, 0.9, "kl", trust_scale=0.0)
    assert th.equal(delta, th.zeros_like(delta)) and th.allclose(mean, mu_env)
    per_state = th.linspace(0, 1, 16).unsqueeze(1)  # one factor per state, broadcast over the action dims
    _, delta = cair_blend(mu_env, sigma, mu_teach, 0.9, "kl", trust_scale=per_state)
    np.testing.assert_allclose(delta.numpy(), (paper_delta * per_state).numpy(), rtol=1e-12)
    _, clipped = cair_blend(mu_env, sigma, mu_teach, 0.9, "kl", trust_scale=3.0)  # never above the paper's trust
    assert th.equal(clipped, paper_delta)


class StubCritic(th.nn.Module):
    """Twin critics Q_j(s, a) = -slope * sum(a) + offset_j: they prefer small actions, and disagree by the offsets."""

    def __init__(self, slope: float, offsets: tuple[float, float]):
        super().__init__()
        self.slope, self.offsets = slope, offsets

    def forward(self, obs, action):
        q = -self.slope * action.sum(dim=1, keepdim=True)
        return tuple(q + offset for offset in self.offsets)


def test_soft_q_filter_leaves_the_blend_to_an_unsure_critic_and_hands_over_to_a_sure_one():
    model = HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, trust_filter="soft_q", seed=0)
    policy = model.policy
    obs = th.zeros(3, 3)
    mean_env = th.zeros(3, 1)
    mean_teach = th.tensor([[1.0], [-1.0], [0.02]])  # worse, better, slightly worse than Env's action (Q prefers small)

    def scale(slope, offsets):
        policy.critic = StubCritic(slope, offsets)
        return policy._soft_q_scale(obs, mean_env, mean_teach).squeeze(1)

    flat = scale(0.0, (0.0, 0.0))  # an untrained, flat critic: the paper's blend
    assert th.equal(flat, th.ones(3))
    sure = scale(10.0, (0.0, 0.05))  # twin critics that agree: Teach's worse action loses its trust
    assert sure[0] < 1e-6 and sure[1] == 1.0 and sure[2] < 0.1
    unsure = scale(10.0, (0.0, 50.0))  # twin critics 50 apart: a gap of 0.2 is within their doubt
    assert unsure[0] > 0.99 * 2 / (1 + np.exp(10 * np.tanh(1.0) / 50)) and unsure[1] == 1.0 and unsure[2] > 0.99
    with pytest.raises(ValueError, match="soft_q"):
        HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, trust_filter="sof_q")


def test_trust_follows_the_teachers_engagement():
    from sb3_cair.teachers import CallableTeacher

    step = {"n": 0}

    def teacher(o, a, r, no, t, i):  # every 5th step for 300 steps, then silent for good
        step["n"] += 1
        return (1 if step["n"] % 5 == 0 else 0) if step["n"] <= 300 else 0

    env = CallableTeacher(gym.make("Pendulum-v1"), teacher)
    model = HandoverCAIR("MlpPolicy", env, policy_kwargs=SMALL, learning_starts=10_000, engagement_window=50, seed=0)
    model.learn(300)
    assert model.policy.engagement_scale == pytest.approx(1.0, abs=0.11)  # a sparse teacher at their own pace
    model.learn(30, reset_num_timesteps=False)
    partly = model.policy.engagement_scale
    model.learn(60, reset_num_timesteps=False)
    assert 0.0 < partly < 1.0 and model.policy.engagement_scale == 0.0  # silent for a whole window: Env acts
    obs = th.as_tensor(env.observation_space.sample()).unsqueeze(0)
    assert th.equal(model.policy.trust(obs), th.zeros(1, 1))
    for bad in (0, -5, 2.5, True):
        with pytest.raises(ValueError, match="engagement_window"):
            HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, engagement_window=bad)
    default = CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL)
    assert default.engagement_window is None and default.policy.engagement_scale == 1.0


@pytest.mark.parametrize("feedback, consistent", [(1, False), (-1, True)])
def test_the_teachers_consistency_with_a_sure_critic(feedback, consistent):
    # Env's critic (stubbed) is sure that Env's action 0.5 is best: every other action has a negative advantage far
    # above the twin critics' spread. A teacher approving everything contradicts it on every transition; one
    # disapproving everything agrees with it.
    from types import SimpleNamespace

    from sb3_cair.cair.trust_factors import TeacherConsistency
    from sb3_cair.common.buffers import FeedbackReplayBuffer

    space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    buffer = FeedbackReplayBuffer(64, gym.spaces.Box(-1.0, 1.0, (3,), np.float32), space, n_envs=1)
    model = SimpleNamespace(
        teach_buffer=buffer,
        _teach_schedule=SimpleNamespace(added=0),
        _vec_normalize_env=None,
        critic=lambda obs, actions: (-10 * (actions - 0.5).abs(), -10 * (actions - 0.5).abs() + 1e-4),
        actor=lambda obs, deterministic=False: th.full((obs.shape[0], 1), 0.5),
    )
    consistency = TeacherConsistency(prior=20)
    rng = np.random.default_rng(0)
    for n in (30, 70, 100):  # more than the buffer holds between two looks: the newest 64 are judged
        for _ in range(n):
            action = rng.uniform(-1, 0.3, (1, 1)).astype(np.float32)  # never Env's own action
            buffer.add(np.zeros((1, 3)), np.zeros((1, 3)), action, np.array([float(feedback)]), np.array([False]), [{}])
            model._teach_schedule.added += 1
        scale = consistency.update(model)
    assert consistency.judged == 200 and consistency.counted == 30 + 64 + 64
    if consistent:
        assert consistency.consistency == 1.0 and scale == 1.0
    else:  # C = 20 / (158 + 20) < 1/2: no trust left
        assert consistency.consistency == pytest.approx(20 / 178) and scale == 0.0


def test_consistency_in_cair_an_untrained_critic_counts_little_saved_and_refused(tmp_path):
    model = HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, learning_starts=50, batch_size=32,
                 consistency_prior=20, seed=0)  # fmt: skip
    model.learn(80)  # 30 steps of updates: the critic's advantages are within its twins' spread almost everywhere
    consistency = model._consistency
    assert consistency.judged == model._teach_schedule.added > 0 and consistency.counted < consistency.judged
    assert model.policy.consistency_scale == consistency.scale >= 0.5
    consistency.prior, consistency.agreed, consistency.counted = 1.0, 4, 7  # as if a sure critic had disagreed
    model.policy.consistency_scale = consistency.scale  # C = 5/8: scale 1/4
    model.save(tmp_path / "model")
    loaded = HandoverCAIR.load(tmp_path / "model")
    assert loaded.policy.consistency_scale == 0.25 and vars(loaded._consistency) == vars(consistency)
    for bad in (0, -1.0, float("inf"), "many", True):
        with pytest.raises(ValueError, match="consistency_prior"):
            HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, consistency_prior=bad)
    default = CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL)
    assert default.consistency_prior is None and default.policy.consistency_scale == 1.0
