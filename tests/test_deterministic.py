"""Same seed, same run: actions, buffers and losses."""

import numpy as np
import torch as th

from sb3_cair import CAIR
from tests.conftest import SMALL, taught_pendulum


def _run(seed):
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=seed)
    model.learn(200)
    obs = np.stack([np.array([np.cos(a), np.sin(a), 0.5], dtype=np.float32) for a in np.linspace(-3, 3, 10)])
    return model, model.predict(obs, deterministic=True)[0]


def test_seeded_runs_are_identical():
    first, actions_1 = _run(3)
    second, actions_2 = _run(3)
    np.testing.assert_array_equal(actions_1, actions_2)
    np.testing.assert_array_equal(first.replay_buffer.actions, second.replay_buffer.actions)
    np.testing.assert_array_equal(first.teach_buffer.rewards, second.teach_buffer.rewards)
    for a, b in zip(first.policy.parameters(), second.policy.parameters(), strict=True):
        assert th.equal(a, b)
    _, actions_3 = _run(4)
    assert not np.array_equal(actions_1, actions_3)
