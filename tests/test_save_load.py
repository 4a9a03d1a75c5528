"""Save/load keeps both learners, their optimizers and entropy coefficients; replay buffers keep both buffers."""

import pickle

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.save_util import save_to_pkl

from sb3_cair import CAIR
from tests.conftest import SMALL, taught_pendulum


def _state(optimizer):
    return [v for s in optimizer.state_dict()["state"].values() for v in s.values() if isinstance(v, th.Tensor)]


@pytest.mark.parametrize("teach_ent_coef", [0.1, "auto_0.2"])
def test_save_load_round_trip(tmp_path, teach_ent_coef):
    env = taught_pendulum()
    model = CAIR(
        "MlpPolicy",
        env,
        kappa=0.7,
        trust="reference",
        teach_ent_coef=teach_ent_coef,
        teach_gamma=0.95,
        learning_starts=50,
        batch_size=32,
        policy_kwargs=SMALL,
        seed=0,
    )
    model.learn(200)
    model.save(tmp_path / "cair")
    loaded = CAIR.load(tmp_path / "cair", env=env)
    obs = np.stack([env.observation_space.sample() for _ in range(20)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(model.trust(obs), loaded.trust(obs))
    assert loaded.kappa == 0.7 and loaded.policy.trust_measure == "reference" and loaded.teach_gamma == 0.95
    for name in ["teach_actor", "teach_critic", "teach_critic_target", "actor", "critic", "critic_target"]:
        for a, b in zip(getattr(model, name).parameters(), getattr(loaded, name).parameters(), strict=True):
            assert th.equal(a, b), name
    for name in ["teach_actor", "teach_critic", "actor", "critic"]:
        for a, b in zip(_state(getattr(model, name).optimizer), _state(getattr(loaded, name).optimizer), strict=True):
            assert th.equal(a, b), name
    assert loaded.teach_actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    assert th.equal(model.log_ent_coef, loaded.log_ent_coef)
    if teach_ent_coef == 0.1:
        assert float(loaded.teach_ent_coef_tensor) == pytest.approx(0.1)
    else:
        assert th.equal(model.teach_log_ent_coef, loaded.teach_log_ent_coef)
        assert not th.equal(loaded.teach_log_ent_coef, th.log(th.tensor([0.2])))  # it was learned, and kept
        for a, b in zip(_state(model.teach_ent_coef_optimizer), _state(loaded.teach_ent_coef_optimizer), strict=True):
            assert th.equal(a, b)
    loaded.learn(50)  # and it trains on


def test_replay_buffers_round_trip(tmp_path):
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, learning_starts=1000, policy_kwargs=SMALL, seed=0)
    model.learn(120)
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    fresh = CAIR("MlpPolicy", env, learning_starts=1000, policy_kwargs=SMALL, seed=0)
    fresh.load_replay_buffer(tmp_path / "buffers.pkl")
    assert fresh.replay_buffer.size() == 120 and fresh.teach_buffer.size() == model.teach_buffer.size() > 0
    np.testing.assert_array_equal(fresh.teach_buffer.rewards, model.teach_buffer.rewards)
    np.testing.assert_array_equal(fresh.replay_buffer.observations, model.replay_buffer.observations)
    assert len(fresh._recent[0]) == len(model._recent[0]) == 101  # delayed feedback can still be credited


def test_plain_sb3_buffer_loads_as_env_buffer_with_a_warning(tmp_path):
    env = taught_pendulum()
    sac = SAC("MlpPolicy", env, learning_starts=1000, policy_kwargs=SMALL)
    sac.learn(60)
    sac.save_replay_buffer(tmp_path / "sac_buffer.pkl")
    model = CAIR("MlpPolicy", env, policy_kwargs=SMALL)
    with pytest.warns(UserWarning, match="Teach"):
        model.load_replay_buffer(tmp_path / "sac_buffer.pkl")
    assert model.replay_buffer.size() == 60 and model.teach_buffer.size() == 0


def test_wrong_file_for_replay_buffer(tmp_path):
    save_to_pkl(tmp_path / "not_a_buffer.pkl", {"hello": 1})
    model = CAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL)
    before = model.replay_buffer
    with pytest.raises(ValueError, match="does not hold replay buffers"):
        model.load_replay_buffer(tmp_path / "not_a_buffer.pkl")
    assert model.replay_buffer is before


def test_loading_a_sac_file_says_so(tmp_path):
    env = taught_pendulum()
    SAC("MlpPolicy", env, policy_kwargs=SMALL).save(tmp_path / "sac")
    with pytest.raises(ValueError, match="saved by another algorithm"):
        CAIR.load(tmp_path / "sac", env=env)


def test_saved_file_has_no_pickled_buffers(tmp_path):
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=1000, policy_kwargs=SMALL)
    model.learn(50)
    model.save(tmp_path / "cair")
    size = (tmp_path / "cair.zip").stat().st_size
    assert size < 500_000, size  # networks and optimizers only
    assert pickle.dumps(model.teach_buffer)  # the buffer itself pickles (save_replay_buffer)
