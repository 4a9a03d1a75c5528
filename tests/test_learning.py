"""CAIR learns from feedback alone: a short run where the environment's reward says nothing and the teacher does."""

import gymnasium as gym
import numpy as np
import torch as th

from sb3_cair import CAIR
from sb3_cair.teachers.base import CallableTeacher
from tests.conftest import SMALL, InfoEnv


def _approves_high(obs, action, reward, next_obs, terminated, info) -> int:
    return 1 if action[0] > 0.5 else -1


def test_teach_learns_what_the_teacher_approves_and_cair_acts_on_it():
    # Reward is always 0, so whatever CAIR learns to do comes from the feedback.
    one_dim = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    env = CallableTeacher(InfoEnv(info_fn=lambda t: {}, action_space=one_dim), _approves_high)
    model = CAIR("MlpPolicy", env, learning_starts=200, batch_size=64, policy_kwargs=SMALL, seed=0)
    obs = np.stack([np.full(3, k / 10.0, dtype=np.float32) for k in range(10)])  # every observation InfoEnv makes
    obs_t, _ = model.policy.obs_to_tensor(obs)
    before = model.predict(obs, deterministic=True)[0]
    assert np.all(before < 0.5)  # a fresh policy does not already do what the teacher wants

    model.learn(1500)

    with th.no_grad():
        teach_action = model.teach_actor(obs_t, deterministic=True).numpy()
    assert np.all(teach_action > 0.5), teach_action.ravel()
    acted = model.predict(obs, deterministic=True)[0]
    assert np.all(model.trust(obs) > 0.5)  # the learners disagree, so CAIR trusts Teach
    assert np.all(acted > 0.5), acted.ravel()  # and acts as the teacher approves
