"""Bad input: a clear error, and nothing stored."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import SAC

from sb3_cair import CAIR
from tests.conftest import SMALL, InfoEnv, taught_pendulum


def test_missing_feedback_key_names_it_and_the_teachers():
    model = CAIR("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs=SMALL)
    with pytest.raises(ValueError, match=r"'feedback'.*sb3_cair\.teachers"):
        model.learn(10)
    assert model.replay_buffer.size() == 0 and model.teach_buffer.size() == 0


@pytest.mark.parametrize("bad", [2, -0.5, 0.3, float("nan"), "good", None, True, [1]])
def test_malformed_feedback_value(bad):
    model = CAIR("MlpPolicy", InfoEnv(lambda t: {"feedback": bad if t == 3 else 1}), policy_kwargs=SMALL)
    with pytest.raises(ValueError, match="feedback"):
        model.learn(10)
    assert model.replay_buffer.size() == 2 and model.teach_buffer.size() == 2  # the bad step stored nothing


@pytest.mark.parametrize("good", [1.0, np.int64(-1), np.float32(0.0), np.array(1)])
def test_numeric_feedback_forms_are_accepted(good):
    model = CAIR("MlpPolicy", InfoEnv(lambda t: {"feedback": good}), learning_starts=1000, policy_kwargs=SMALL)
    model.learn(5)
    assert model.teach_buffer.size() == (0 if float(good) == 0 else 5)


@pytest.mark.parametrize("steps_ago", [-1, 1.5, [], "1", 500, 7])
def test_bad_credit_offsets(steps_ago):
    info = {"feedback": 1, "feedback_steps_ago": steps_ago}
    model = CAIR("MlpPolicy", InfoEnv(lambda t: info if t == 3 else {"feedback": 0}), policy_kwargs=SMALL)
    with pytest.raises(ValueError, match="feedback_steps_ago"):
        model.learn(10)
    assert model.teach_buffer.size() == 0 and model.replay_buffer.size() == 2


def test_non_box_action_space():
    env = InfoEnv(action_space=gym.spaces.Discrete(3))
    with pytest.raises(ValueError, match="Box"):
        CAIR("MlpPolicy", env)


@pytest.mark.parametrize("kappa", [-0.1, 1.01, float("nan"), "high"])
def test_kappa_out_of_range(kappa):
    with pytest.raises(ValueError, match="kappa"):
        CAIR("MlpPolicy", taught_pendulum(), kappa=kappa)


def test_unknown_trust_option():
    with pytest.raises(ValueError, match="trust_measure must be one of"):
        CAIR("MlpPolicy", taught_pendulum(), trust_measure="cosine")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(teach_buffer_size=0), "teach_buffer_size"),
        (dict(teach_gamma=1.5), "teach_gamma"),
        (dict(teach_ent_coef="often"), "teach_ent_coef"),
        (dict(teach_ent_coef="auto_-1"), "teach_ent_coef"),
        (dict(feedback_horizon=-2), "feedback_horizon"),
        (dict(feedback_key=""), "feedback_key"),
    ],
)
def test_bad_teach_hyperparameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, **kwargs)


def test_sac_policy_is_refused():
    from stable_baselines3.sac.policies import SACPolicy

    with pytest.raises(ValueError, match="CAIRPolicy"):
        CAIR(SACPolicy, taught_pendulum())
    assert SAC("MlpPolicy", taught_pendulum())  # the same env is fine for SAC
