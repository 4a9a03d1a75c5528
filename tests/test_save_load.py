"""Save/load keeps both learners, their optimizers and entropy coefficients; replay buffers keep both buffers."""

import pickle
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.save_util import save_to_pkl

from sb3_cair import CAIR
from sb3_cair.cair.policies import cair_blend
from sb3_cair.experimental import HandoverCAIR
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
        trust_measure="reference",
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
    # only the filled rows are written (1,000,000 rows of a 3-D observation, both ways, would be 24 MB and more),
    # and both ends have their buffers' full capacity, the empty rows zeros
    assert (tmp_path / "buffers.pkl").stat().st_size < 200_000
    for buffers in (model, fresh):
        assert buffers.replay_buffer.observations.shape[0] == buffers.replay_buffer.buffer_size == 1_000_000
        assert buffers.teach_buffer.actions.shape[0] == buffers.teach_buffer.buffer_size
    assert not fresh.replay_buffer.next_observations[120:].any()
    fresh.learning_starts = 0
    fresh.learn(30)  # and both go on filling them
    assert fresh.replay_buffer.size() == 150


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


# ---------------------------------------------------------------- settings that save, load and resume keep


def _obs(env, n=20):
    return np.stack([env.observation_space.sample() for _ in range(n)])


def test_blend_settings_set_on_the_policy_are_saved(tmp_path):
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(100)
    model.policy.kappa = 0.3
    model.policy.trust_measure = "reference"
    model.save(tmp_path / "cair")
    loaded = CAIR.load(tmp_path / "cair", env=env)
    assert loaded.kappa == 0.3 and loaded.policy.trust_measure == "reference"
    obs = _obs(env)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("how", ["keyword", "custom_objects"])
def test_load_applies_blend_settings(tmp_path, how):
    env = taught_pendulum()
    CAIR("MlpPolicy", env, policy_kwargs=SMALL, seed=0).save(tmp_path / "cair")
    settings = dict(kappa=0.2, trust_measure="reference", trust_filter="q")
    if how == "keyword":
        loaded = CAIR.load(tmp_path / "cair", env=env, **settings)
    else:
        loaded = CAIR.load(tmp_path / "cair", env=env, custom_objects=dict(settings))
    assert (loaded.kappa, loaded.policy.kappa, loaded.policy.trust_measure, loaded.policy.trust_filter) == (
        0.2, 0.2, "reference", "q",
    )  # fmt: skip
    assert loaded.trust(_obs(env)).shape == (20, 1)  # the method, not shadowed by the keyword
    assert not {"kappa", "trust", "trust_filter"} & set(vars(loaded))
    loaded.save(tmp_path / "again")
    again = CAIR.load(tmp_path / "again", env=env)
    assert (again.kappa, again.policy.trust_measure, again.policy.trust_filter) == (0.2, "reference", "q")


def test_load_refuses_bad_blend_settings_before_loading(tmp_path):
    env = taught_pendulum()
    CAIR("MlpPolicy", env, policy_kwargs=SMALL).save(tmp_path / "cair")
    with pytest.raises(ValueError, match="kappa must be in"):
        CAIR.load(tmp_path / "cair", env=env, kappa=1.5)
    with pytest.raises(ValueError, match="trust_measure must be one of"):
        CAIR.load(tmp_path / "cair", env=env, trust_measure="mine")
    with pytest.raises(ValueError, match="two values for kappa"):
        CAIR.load(tmp_path / "cair", env=env, kappa=0.2, custom_objects={"kappa": 0.3})


def test_conflicting_blend_settings_are_refused():
    env = taught_pendulum()
    with pytest.raises(ValueError, match="disagree"):
        CAIR("MlpPolicy", env, kappa=0.2, policy_kwargs=dict(kappa=0.9))
    with pytest.raises(ValueError, match="disagree"):
        CAIR("MlpPolicy", env, policy_kwargs=dict(trust_measure="reference"))
    model = CAIR("MlpPolicy", env, kappa=0.4, policy_kwargs=dict(kappa=0.4, **SMALL))  # the same value twice is fine
    assert model.kappa == 0.4


def _delayed_pendulum():
    from sb3_cair.teachers import DelayedFeedback

    return DelayedFeedback(taught_pendulum(silent_every=0), steps=3)


def test_resume_with_a_delayed_teacher_without_the_buffer_warns_once(tmp_path):
    env = _delayed_pendulum()
    # Unseeded: a seeded model reseeds the env at its first reset, which starts the teacher's stream afresh.
    model = CAIR("MlpPolicy", env, learning_starts=1000, policy_kwargs=SMALL)
    model.learn(60)
    model.save(tmp_path / "cair")
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    loaded = CAIR.load(tmp_path / "cair", env=env)  # the teacher's pending feedback is about earlier steps
    with pytest.warns(UserWarning, match="dropped") as caught:
        loaded.learn(20, reset_num_timesteps=False)
    assert sum("dropped" in str(w.message) for w in caught) == 1
    # the first steps' feedback was about transitions the loaded model never saw; the rest is stored
    assert 0 < loaded.teach_buffer.size() < 20

    with_buffer = CAIR.load(tmp_path / "cair", env=env)
    with_buffer.load_replay_buffer(tmp_path / "buffers.pkl")
    before = with_buffer.teach_buffer.size()
    import warnings as w

    with w.catch_warnings():
        w.simplefilter("error")  # nothing is dropped: the recent transitions came back with the buffer
        with_buffer.learn(20, reset_num_timesteps=False)
    assert with_buffer.teach_buffer.size() == before + 20


def test_credit_to_unseen_history_in_a_fresh_model_says_what_to_do():
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=1000, policy_kwargs=SMALL)
    model._setup_learn(10)
    infos = [{"feedback": 1, "feedback_steps_ago": 2}]
    with pytest.raises(ValueError, match="load_replay_buffer"):
        model._read_feedback(infos)


def test_steps_ago_as_a_0d_array():
    from sb3_cair.common.feedback import validate_steps_ago

    assert validate_steps_ago(np.array(2), "feedback_steps_ago", 10) == (2,)
    with pytest.raises(ValueError, match="non-negative integers"):
        validate_steps_ago(np.array(-1), "feedback_steps_ago", 10)


def test_reset_noise_resamples_both_learners_gsde_matrices():
    model = CAIR("MlpPolicy", taught_pendulum(), use_sde=True, policy_kwargs=SMALL, seed=0)
    env_before = model.actor.action_dist.exploration_mat.clone()
    teach_before = model.teach_actor.action_dist.exploration_mat.clone()
    model.policy.reset_noise()
    assert not th.equal(model.actor.action_dist.exploration_mat, env_before)
    assert not th.equal(model.teach_actor.action_dist.exploration_mat, teach_before)


def test_enjoy_loads_without_full_size_buffers(tmp_path):
    from sb3_cair.zoo import _to_enjoy

    env = taught_pendulum()
    CAIR("MlpPolicy", env, policy_kwargs=SMALL).save(tmp_path / "cair")
    loaded = _to_enjoy("cair").load(tmp_path / "cair", env=env)
    assert type(loaded) is CAIR and loaded.replay_buffer.buffer_size == 1 and loaded.teach_buffer.buffer_size == 1


@pytest.mark.filterwarnings("ignore::torch.jit.TracerWarning")  # torch.distributions' argument checks
def test_exported_blend_acts_as_predict():
    from sb3_cair.cair import ExportableBlend

    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(150)
    model.policy.set_training_mode(False)
    obs = _obs(env).astype(np.float32)
    traced = th.jit.trace(ExportableBlend(model.policy), th.as_tensor(obs))
    with th.no_grad():
        exported = model.policy.unscale_action(traced(th.as_tensor(obs)).numpy())
        env_only = model.policy.unscale_action(model.actor(th.as_tensor(obs), deterministic=True).numpy())
    np.testing.assert_allclose(exported, model.predict(obs, deterministic=True)[0], atol=1e-6)
    assert not np.allclose(env_only, exported)  # exporting model.actor would lose the teacher's part


def test_files_of_the_wrong_kind_say_what_they_are(tmp_path):
    env = taught_pendulum()
    model = CAIR("MlpPolicy", env, policy_kwargs=SMALL)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    (tmp_path / "notes.txt").write_text("not a model")
    with pytest.raises(ValueError, match=r"is a pickle, not a saved model.*load_replay_buffer"):
        CAIR.load(tmp_path / "buffers.pkl", env=env)
    with pytest.raises(ValueError, match="wasn't a zip-file"):
        CAIR.load(tmp_path / "notes.txt", env=env)
    before = model.replay_buffer
    with pytest.raises(ValueError, match=r"zip archive.*CAIR\.load"):
        model.load_replay_buffer(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="not a pickle"):
        model.load_replay_buffer(tmp_path / "notes.txt")
    assert model.replay_buffer is before  # nothing lost


def test_a_model_saved_by_the_previous_version_goes_on_where_it_was():
    # tests/data/cair_0_1_engagement.zip: saved by sb3-cair 0.1 at commit b0eeb63 (Pendulum-v1, a teacher speaking
    # on every third step, engagement_window=20, teach_updates_per_feedback=0.5, 120 steps), which kept Teach's
    # schedule and the engagement factor's counts in attributes of the model.
    from pathlib import Path

    from sb3_cair.teachers import CallableTeacher

    saved = Path(__file__).parent / "data" / "cair_0_1_engagement.zip"
    env = CallableTeacher(gym.make("Pendulum-v1"), lambda o, a, r, no, t, i: 1)
    model = HandoverCAIR.load(saved, env=env)
    assert vars(model._teach_schedule) == {"per_feedback": 0.5, "added": 40, "added_at_update": 40, "credit": 0.0}
    engagement = model._engagement
    assert engagement is not None and (engagement.steps, engagement.spoken, engagement.recent_spoken) == (118, 40, 7)
    assert list(engagement.recent) == [i % 3 == 1 for i in range(20)] and engagement.recent.maxlen == 20
    assert model.policy.engagement_scale == engagement.factor == 1.0
    assert not any(name.startswith(("_teach_added", "_teach_update_credit", "_engagement_")) for name in vars(model))
    model.learn(30, reset_num_timesteps=False)  # and it trains on
    assert model._teach_schedule.added == 70 and engagement.steps == 148


def test_trust_is_renamed_trust_measure_and_the_old_name_works_with_a_warning(tmp_path):
    env = taught_pendulum()
    with pytest.warns(FutureWarning, match="trust is renamed trust_measure"):
        model = CAIR("MlpPolicy", env, trust="reference", policy_kwargs=SMALL)
    assert model.policy.trust_measure == "reference" and callable(model.trust)
    with pytest.raises(ValueError, match="give trust_measure only"):
        CAIR("MlpPolicy", env, trust="reference", trust_measure="squashed", policy_kwargs=SMALL)
    model.save(tmp_path / "m")
    with pytest.warns(FutureWarning, match="CAIR.load: trust is renamed"):
        loaded = CAIR.load(tmp_path / "m", env=env, trust="squashed")
    assert loaded.policy.trust_measure == "squashed"
    with pytest.warns(FutureWarning, match="cair_blend: trust is renamed"):
        _, old = cair_blend(th.zeros(2, 1), th.ones(2, 1), th.ones(2, 1), 0.9, trust="reference")
    _, new = cair_blend(th.zeros(2, 1), th.ones(2, 1), th.ones(2, 1), 0.9, "reference")
    assert th.equal(old, new)
    # a model saved before the rename (its policy_kwargs say "trust") loads without a warning and keeps its measure
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        old_model = HandoverCAIR.load(Path(__file__).parent / "data" / "cair_0_1_engagement.zip", env=env)
    assert old_model.policy.trust_measure == "kl" and "trust" not in old_model.policy_kwargs
    assert "trust" not in vars(old_model) and callable(old_model.trust)
