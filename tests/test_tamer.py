"""Deep TAMER and DQN-TAMER: H learns a rule, alpha_h decays, credit windows, save/load, and bad input."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env

from sb3_cair import CAIR, DQNTAMER, DeepTAMER
from sb3_cair.teachers import CallableTeacher, CreditWindow, DelayedFeedback, SparseFeedback
from tests.conftest import InfoEnv, taught_pendulum

TINY = dict(net_arch=[32, 32])
LEARNERS = [DeepTAMER, DQNTAMER]


class HalfPlane(gym.Env):
    """Observations drawn uniformly from [-1, 1]^2 at every step, three actions, no reward."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), 0.0, False, self.t >= 50, {}


def approved_action(obs: np.ndarray) -> int:
    return 0 if obs[0] > 0 else 1


def half_plane_teacher() -> CallableTeacher:
    return CallableTeacher(HalfPlane(), lambda obs, action, *_: 1 if int(action) == approved_action(obs) else -1)


class Counter(gym.Env):
    """The observation is the number of steps taken since the seeded reset (across episodes of 7 steps)."""

    observation_space = gym.spaces.Box(0.0, 1e6, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self):
        self.total = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.total = 0
        self.t = 0
        return np.array([self.total], np.float32), {}

    def step(self, action):
        self.total += 1
        self.t += 1
        return np.array([self.total], np.float32), 0.0, False, self.t >= 7, {}


@pytest.mark.parametrize("cls", LEARNERS)
def test_h_learns_a_fixed_approval_rule_in_a_few_hundred_steps(cls):
    kwargs = {} if cls is DeepTAMER else dict(learning_starts=10_000)  # H alone: Q does not train in these steps
    model = cls("MlpPolicy", half_plane_teacher(), h_learning_rate=1e-3, policy_kwargs=TINY, seed=0, **kwargs)
    states = np.random.default_rng(1).uniform(-1, 1, (1000, 2)).astype(np.float32)
    rule = np.array([approved_action(s) for s in states])
    before = np.mean(model.feedback_model(states).argmax(axis=1) == rule)
    model.learn(300)
    after_h = np.mean(model.feedback_model(states).argmax(axis=1) == rule)
    after_actions = np.mean(model.predict(states, deterministic=True)[0] == rule)
    assert after_h >= 0.85 and after_actions >= 0.85, (before, after_h, after_actions)
    assert model.h_buffer.size() == 300 and model._h_n_updates == 300 + 30  # one per feedback, one every 10 steps


@pytest.mark.parametrize("n_envs", [1, 2])
def test_alpha_h_decays_by_its_factor_at_every_step(n_envs):
    env = make_vec_env(half_plane_teacher, n_envs=n_envs)
    model = DQNTAMER("MlpPolicy", env, alpha_h=0.8, alpha_h_decay=0.99, learning_starts=10_000, policy_kwargs=TINY)
    model.learn(60)
    assert model.num_timesteps >= 60  # whole rounds of train_freq steps
    assert model.alpha_h == pytest.approx(0.8 * 0.99**model.num_timesteps, rel=1e-5)
    assert model.alpha_q == 1.0


def test_deep_tamer_acts_on_h_alone_and_does_not_decay():
    model = DeepTAMER("MlpPolicy", half_plane_teacher(), policy_kwargs=TINY, seed=0)
    q_before = [p.clone() for p in model.q_net.parameters()]
    model.learn(100)
    assert (model.alpha_q, model.alpha_h, model.exploration_rate) == (0.0, 1.0, 0.0)
    assert all(th.equal(a, b) for a, b in zip(q_before, model.q_net.parameters(), strict=True))
    states = np.random.default_rng(0).uniform(-1, 1, (50, 2)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(states, deterministic=True)[0], model.feedback_model(states).argmax(axis=1))
    with pytest.raises(ValueError, match="alpha_q"):
        DeepTAMER("MlpPolicy", half_plane_teacher(), alpha_q=1.0)


def test_action_rule_is_the_weighted_sum_of_q_and_h():
    model = DQNTAMER("MlpPolicy", half_plane_teacher(), alpha_q=0.7, alpha_h=2.0, policy_kwargs=TINY, seed=0)
    model.learn(50)
    states = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (50, 2)).astype(np.float32))
    with th.no_grad():
        expected = (0.7 * model.q_net(states) + 2.0 * model.h_net(states)).argmax(dim=1)
    np.testing.assert_array_equal(model.predict(states.numpy(), deterministic=True)[0], expected.numpy())


def _window_weights_by_grid(t: int, step_seconds: float, window: tuple[float, float]) -> dict[int, float]:
    """Independent computation: the reaction delay uniform over the window, on a fine grid of delays; the signal at
    the end of step t, step k's frame shown over [(k - 1) * dt, k * dt). Returns {step: weight}."""
    lo, hi = window
    delays = lo + (np.arange(400_000) + 0.5) * (hi - lo) / 400_000
    seen_at = t * step_seconds - delays
    steps = np.floor(seen_at / step_seconds + 1e-9).astype(int) + 1
    steps_found, counts = np.unique(steps, return_counts=True)
    return {int(k): c / len(delays) for k, c in zip(steps_found, counts, strict=True) if k >= 1}


@pytest.mark.parametrize("step_seconds, window", [(0.1, (0.2, 4.0)), (0.25, (0.2, 4.0)), (0.3, (0.1, 0.8))])
def test_credit_window_credits_exactly_the_steps_it_says(step_seconds, window):
    signal_steps = {3, 25, 26, 60}
    teacher = CallableTeacher(
        Counter(), lambda obs, action, reward, next_obs, *_: 1 if int(next_obs[0]) in signal_steps else 0
    )
    env = CreditWindow(teacher, step_seconds=step_seconds, window=window)
    model = DeepTAMER("MlpPolicy", env, policy_kwargs=TINY, h_train_freq=10_000, seed=0)
    model.learn(70)
    n = model.h_buffer.size()
    # The transition of step k was taken in observation k - 1.
    got = sorted(zip(model.h_buffer.observations[:n, 0, 0].astype(int) + 1, model.h_buffer.weights[:n], strict=True))
    expected = sorted(
        (k, w) for t in sorted(signal_steps) for k, w in _window_weights_by_grid(t, step_seconds, window).items() if w > 1e-6
    )
    assert [k for k, _ in got] == [k for k, _ in expected]
    np.testing.assert_allclose([w for _, w in got], [w for _, w in expected], atol=1e-4)
    assert set(model.h_buffer.rewards[:n, 0]) == {1.0}


def test_credit_window_with_a_late_teacher_includes_the_true_step():
    teacher = CallableTeacher(Counter(), lambda obs, action, reward, next_obs, *_: 1 if int(next_obs[0]) == 10 else 0)
    env = CreditWindow(DelayedFeedback(teacher, steps=5), step_seconds=0.1, window=(0.2, 1.0))
    model = DeepTAMER("MlpPolicy", env, policy_kwargs=TINY, seed=0)
    model.learn(20)
    steps = model.h_buffer.observations[: model.h_buffer.size(), 0, 0].astype(int) + 1
    assert sorted(steps) == [6, 7, 8, 9, 10, 11, 12, 13] and 10 in steps  # offsets 2-9 from step 15


def test_credit_window_rejects_bad_settings():
    teacher = half_plane_teacher()
    with pytest.raises(ValueError, match="step_seconds"):
        CreditWindow(teacher, step_seconds=0)
    with pytest.raises(ValueError, match="window"):
        CreditWindow(teacher, window=(1.0, 0.5))


def test_save_load_round_trip_gives_identical_actions(tmp_path):
    model = DQNTAMER("MlpPolicy", half_plane_teacher(), learning_starts=50, h_learning_rate=1e-3, policy_kwargs=TINY, seed=0)
    model.learn(200)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    loaded = DQNTAMER.load(tmp_path / "model", env=half_plane_teacher())
    states = np.random.default_rng(0).uniform(-1, 1, (200, 2)).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(states, deterministic=True)[0], model.predict(states, deterministic=True)[0])
    np.testing.assert_array_equal(loaded.feedback_model(states), model.feedback_model(states))
    assert loaded.alpha_h == model.alpha_h < 1.0 and loaded.alpha_h_decay == model.alpha_h_decay
    saved_state = model.policy.h_optimizer.state_dict()["state"]
    loaded_state = loaded.policy.h_optimizer.state_dict()["state"]
    assert saved_state.keys() == loaded_state.keys() and all(
        th.equal(saved_state[i]["exp_avg"], loaded_state[i]["exp_avg"]) for i in saved_state
    )
    assert loaded.h_buffer.size() == 0 and loaded._history_unknown
    loaded.load_replay_buffer(tmp_path / "buffers.pkl")
    assert loaded.h_buffer.size() == model.h_buffer.size() == 200 and loaded.replay_buffer.size() == 200
    np.testing.assert_array_equal(loaded.h_buffer.weights, model.h_buffer.weights)
    assert len(loaded._recent[0]) == len(model._recent[0])
    loaded.learn(20, reset_num_timesteps=False)  # training goes on


def test_deep_tamer_round_trip(tmp_path):
    model = DeepTAMER("MlpPolicy", half_plane_teacher(), policy_kwargs=TINY, seed=0)
    model.learn(100)
    model.save(tmp_path / "deep")
    loaded = DeepTAMER.load(tmp_path / "deep")
    states = np.random.default_rng(0).uniform(-1, 1, (100, 2)).astype(np.float32)
    np.testing.assert_array_equal(loaded.predict(states, deterministic=True)[0], model.predict(states, deterministic=True)[0])
    assert loaded.alpha_q == 0.0


def test_logs_h_loss_and_alpha_h(tmp_path):
    from stable_baselines3.common.logger import configure

    model = DQNTAMER("MlpPolicy", half_plane_teacher(), learning_starts=10, policy_kwargs=TINY, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(120, log_interval=1)
    with open(tmp_path / "progress.csv") as file:
        rows = list(csv.DictReader(file))
    assert rows and all(float(r["train/h_loss"]) >= 0 for r in rows if r["train/h_loss"])
    alphas = [float(r["train/alpha_h"]) for r in rows]
    assert alphas == sorted(alphas, reverse=True) and alphas[-1] < 1.0
    assert {"rollout/feedback_rate", "rollout/h_buffer_size", "train/loss"} <= set(rows[0])


# ------------------------------------------------------------------ bad input: what CAIR refuses, refused here too

DISCRETE = gym.spaces.Discrete(3)


@pytest.mark.parametrize("cls", LEARNERS)
def test_missing_feedback_key(cls):
    model = cls("MlpPolicy", InfoEnv(lambda t: {}, action_space=DISCRETE), policy_kwargs=TINY)
    with pytest.raises(ValueError, match=rf"{cls.__name__} needs teacher feedback.*'feedback'.*sb3_cair\.teachers"):
        model.learn(10)
    assert model.replay_buffer.size() == 0 and model.h_buffer.size() == 0


@pytest.mark.parametrize("cls", LEARNERS)
@pytest.mark.parametrize("bad", [2, -0.5, float("nan"), "good", None, True, [1]])
def test_malformed_feedback_value(cls, bad):
    model = cls(
        "MlpPolicy", InfoEnv(lambda t: {"feedback": bad if t == 3 else 1}, DISCRETE), buffer_size=100, policy_kwargs=TINY
    )
    with pytest.raises(ValueError, match="feedback"):
        model.learn(10)
    assert model.replay_buffer.size() == 2 and model.h_buffer.size() == 2  # the bad step stored nothing


@pytest.mark.parametrize("cls", LEARNERS)
@pytest.mark.parametrize(
    "extra, match",
    [
        (dict(feedback_steps_ago=-1), "feedback_steps_ago"),
        (dict(feedback_steps_ago=500), "feedback_horizon"),
        (dict(feedback_steps_ago=7), "before the first one"),
        (dict(feedback_steps_ago=[0, 1], feedback_weights=[0.5]), "feedback_weights"),
        (dict(feedback_steps_ago=[0, 1], feedback_weights=[0.9, 0.9]), "sum to at most 1"),
        (dict(feedback_weights=[-0.1]), "non-negative"),
        (dict(feedback_weights="half"), "feedback_weights"),
    ],
)
def test_bad_credit(cls, extra, match):
    info = {"feedback": 1, **extra}
    model = cls(
        "MlpPolicy", InfoEnv(lambda t: info if t == 3 else {"feedback": 0}, DISCRETE), buffer_size=100, policy_kwargs=TINY
    )
    with pytest.raises(ValueError, match=match):
        model.learn(10)
    assert model.h_buffer.size() == 0 and model.replay_buffer.size() == 2


def test_nan_observation_stores_nothing():
    class NanEnv(InfoEnv):
        def step(self, action):
            obs, *rest = super().step(action)
            return (obs * np.nan if self.t == 4 else obs), *rest

    model = DQNTAMER("MlpPolicy", NanEnv(action_space=DISCRETE), buffer_size=100, policy_kwargs=TINY)
    with pytest.raises(ValueError, match="NaN"):
        model.learn(10)
    assert model.replay_buffer.size() == 3 and model.h_buffer.size() == 3


@pytest.mark.parametrize("cls", LEARNERS)
def test_continuous_action_space_is_refused(cls):
    with pytest.raises(ValueError, match=r"Discrete.*CAIR"):
        cls("MlpPolicy", taught_pendulum())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha_q=-1.0), "alpha_q"),
        (dict(alpha_h=float("nan")), "alpha_h"),
        (dict(alpha_q=0.0, alpha_h=0.0), "both 0"),
        (dict(alpha_h_decay=0.0), "alpha_h_decay"),
        (dict(alpha_h_decay=1.5), "alpha_h_decay"),
        (dict(h_learning_rate=0), "h_learning_rate"),
        (dict(h_buffer_size=0), "h_buffer_size"),
        (dict(h_batch_size=2.5), "h_batch_size"),
        (dict(h_train_freq=True), "h_train_freq"),
        (dict(h_max_grad_norm=-1), "h_max_grad_norm"),
        (dict(feedback_horizon=-2), "feedback_horizon"),
        (dict(feedback_key=""), "feedback_key"),
        (dict(policy_kwargs=dict(alpha_h=0.5)), "disagree"),
    ],
)
def test_bad_hyperparameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DQNTAMER("MlpPolicy", half_plane_teacher(), **kwargs)


def test_dqn_policy_is_refused():
    from stable_baselines3.dqn.policies import DQNPolicy

    with pytest.raises(ValueError, match="TAMERPolicy"):
        DQNTAMER(DQNPolicy, half_plane_teacher())


def test_files_of_the_wrong_kind(tmp_path):
    model = DQNTAMER("MlpPolicy", half_plane_teacher(), learning_starts=10, policy_kwargs=TINY, buffer_size=100)
    model.learn(20)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    with pytest.raises(ValueError, match="pickle, not a saved model"):
        DQNTAMER.load(tmp_path / "buffers.pkl")
    with pytest.raises(ValueError, match=r"zip archive.*DQNTAMER\.load"):
        model.load_replay_buffer(tmp_path / "model.zip")
    (tmp_path / "text.pkl").write_text("not a pickle")
    with pytest.raises(ValueError, match="not a pickle"):
        model.load_replay_buffer(tmp_path / "text.pkl")
    dqn = DQN("MlpPolicy", HalfPlane(), policy_kwargs=TINY, buffer_size=100)
    dqn.save(tmp_path / "dqn")
    with pytest.raises(ValueError, match="TAMERPolicy"):
        DQNTAMER.load(tmp_path / "dqn")
    cair = CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=TINY, buffer_size=100, teach_buffer_size=10)
    cair.save_replay_buffer(tmp_path / "cair.pkl")
    with pytest.raises(ValueError, match="holds CAIR's buffers"):
        model.load_replay_buffer(tmp_path / "cair.pkl")
    assert model.h_buffer.size() == 20  # nothing lost
    # ... and the other way round: CAIR refuses DQN-TAMER's file, and keeps its own buffers.
    with pytest.raises(ValueError, match=r"holds DQNTAMER's buffers \(its feedback buffer is its 'h_buffer'\)"):
        cair.load_replay_buffer(tmp_path / "buffers.pkl")
    assert cair.teach_buffer.buffer_size == 10 and cair.replay_buffer.buffer_size == 100


def test_sparse_oracle_rate_reaches_the_learner():
    env = SparseFeedback(half_plane_teacher(), prob=0.2)
    model = DQNTAMER("MlpPolicy", env, learning_starts=10_000, policy_kwargs=TINY, seed=0)
    model.learn(500)
    assert 60 <= model.h_buffer.size() <= 140  # about a fifth of the steps


# ------------------------------------------------------------------ the three options beyond the paper


class Shifted(HalfPlane):
    """HalfPlane's observations far from zero and on different scales (what standardizing is for)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def _move(self, obs):
        return (obs * np.array([50.0, 0.5]) + np.array([200.0, -3.0])).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        return self._move(obs), info

    def step(self, action):
        obs, *rest = super().step(action)
        return (self._move(obs), *rest)


def test_h_standardize_inputs_keeps_the_running_statistics_of_the_states_seen(tmp_path):
    env = CallableTeacher(Shifted(), lambda *_: 1)
    model = DQNTAMER("MlpPolicy", env, h_standardize_inputs=True, learning_starts=10**6, policy_kwargs=TINY, seed=0)
    seen = []
    model.learn(120, callback=lambda locals_, _: seen.append(locals_["new_obs"].copy()) or True)  # the state reached
    seen = np.concatenate(seen)
    policy = model.policy
    assert int(policy.h_obs_count) == len(seen) == 120
    np.testing.assert_allclose(policy.h_obs_mean.numpy(), seen.mean(axis=0), rtol=1e-4)
    np.testing.assert_allclose(policy.h_obs_var.numpy(), seen.var(axis=0), rtol=1e-3)
    obs = th.as_tensor(seen[:5])
    standardized = (obs - policy.h_obs_mean) / th.sqrt(policy.h_obs_var + 1e-8)
    with th.no_grad():
        np.testing.assert_allclose(policy.h_values(obs).numpy(), policy.h_net(standardized).numpy(), rtol=1e-5)
        q_on_raw = policy.q_net(obs).numpy()  # Q sees the observations as they are
    model.save(tmp_path / "m")
    loaded = DQNTAMER.load(tmp_path / "m")
    assert loaded.policy.h_standardize_inputs and int(loaded.policy.h_obs_count) == 120
    np.testing.assert_array_equal(loaded.policy.h_obs_mean.numpy(), policy.h_obs_mean.numpy())
    with th.no_grad():
        np.testing.assert_allclose(loaded.policy.q_net(obs).numpy(), q_on_raw)


def test_standardized_inputs_let_h_learn_a_rule_on_badly_scaled_observations():
    def agreement(**options):
        teacher = CallableTeacher(Shifted(), lambda obs, action, *_: 1 if int(action) == (0 if obs[0] > 200 else 1) else -1)
        model = DeepTAMER("MlpPolicy", teacher, h_learning_rate=1e-3, policy_kwargs=TINY, seed=0, **options)
        model.learn(600)
        rng = np.random.default_rng(1)
        probe = Shifted()._move(rng.uniform(-1, 1, (400, 2)))
        best = model.feedback_model(probe)[:, :2].argmax(axis=1)
        return float(np.mean(best == np.where(probe[:, 0] > 200, 0, 1)))

    assert agreement(h_standardize_inputs=True) > 0.85 > agreement()


def test_h_scale_q_puts_h_on_q_s_spread_in_each_state():
    model = DQNTAMER("MlpPolicy", half_plane_teacher(), h_scale="q", alpha_h=0.5, policy_kwargs=TINY, seed=0)
    policy = model.policy
    with th.no_grad():
        for layer in policy.q_net.q_net:  # Q with a spread of tens over the actions
            if isinstance(layer, th.nn.Linear):
                layer.weight.mul_(40.0)
        obs = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (64, 2)).astype(np.float32))
        q, h = policy.q_net(obs), policy.h_net(obs)
        spread = ((q.max(dim=1, keepdim=True).values - q.min(dim=1, keepdim=True).values) / 2).clamp_min(1.0)
        assert float(spread.max()) > 5.0
        np.testing.assert_allclose(policy.scores(obs).numpy(), (q + 0.5 * h * spread).numpy(), rtol=1e-5, atol=1e-5)
        plain = DQNTAMER("MlpPolicy", half_plane_teacher(), alpha_h=0.5, policy_kwargs=TINY, seed=0).policy
        plain.load_state_dict(policy.state_dict())
        np.testing.assert_allclose(plain.scores(obs).numpy(), (q + 0.5 * h).numpy(), rtol=1e-5, atol=1e-5)


def test_h_from_start_acts_on_h_during_the_warm_up():
    def warm_up_actions(**options):
        model = DQNTAMER("MlpPolicy", half_plane_teacher(), learning_starts=10**6, exploration_initial_eps=0.0,
                         exploration_final_eps=0.0, alpha_h_decay=1.0, policy_kwargs=TINY, seed=0, **options)  # fmt: skip
        with th.no_grad():  # an H that prefers action 2 everywhere, by far
            model.policy.h_net.q_net[-1].bias.copy_(th.tensor([0.0, 0.0, 100.0]))
        model._setup_learn(50)
        return [int(model._sample_action(model.learning_starts)[0][0]) for _ in range(50)]

    assert warm_up_actions(h_from_start=True) == [2] * 50
    assert len(set(warm_up_actions())) == 3  # SB3's warm-up: uniformly random


@pytest.mark.parametrize("kwargs", [dict(h_scale="Q"), dict(h_standardize_inputs="yes"), dict(h_from_start=1)])
def test_tamer_options_bad_values(kwargs):
    with pytest.raises(ValueError, match="must be"):
        DQNTAMER("MlpPolicy", half_plane_teacher(), policy_kwargs=TINY, **kwargs)


def test_the_feedback_mixin_checks_its_place_and_its_declarations():
    from stable_baselines3 import SAC

    from sb3_cair.common.collect import FeedbackCollector

    with pytest.raises(TypeError, match=r"must list FeedbackCollector before"):

        class Bypassed(SAC, FeedbackCollector):  # the SB3 algorithm first: its methods would bypass the mixin's
            def _credit(self, *args):
                pass

    with pytest.raises(TypeError, match="must declare feedback_buffer_name"):

        class Undeclared(FeedbackCollector, SAC):
            def _credit(self, *args):
                pass

    class Declared(FeedbackCollector, SAC):
        feedback_buffer_name = "my_buffer"
        feedback_learner = "my learner"

        def _credit(self, *args):
            pass

    # The mixin keeps its own state out of saved models, without the algorithm listing it.
    for algo in (CAIR, DQNTAMER):
        assert set(FeedbackCollector.FEEDBACK_STATE) <= set(algo._excluded_save_params(algo.__new__(algo)))
    assert Declared.feedback_buffer_name == "my_buffer"
