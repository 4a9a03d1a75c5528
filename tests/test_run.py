"""CAIR runs wherever SAC runs: VecEnvs, callbacks, VecNormalize, TensorBoard, evaluate_policy, gSDE, Dict obs."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecNormalize

from sb3_cair import CAIR
from sb3_cair.teachers.base import CallableTeacher
from tests.conftest import SMALL, taught_pendulum


@pytest.mark.parametrize("n_envs", [1, 2])
def test_smoke_pendulum(n_envs):
    env = make_vec_env(taught_pendulum, n_envs=n_envs, seed=0)
    model = CAIR("MlpPolicy", env, learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0)
    model.learn(400)
    assert model.num_timesteps == 400
    assert model._n_updates > 0 and model._teach_n_updates > 0
    assert model.replay_buffer.size() == 400 // n_envs


def test_logs_teach_and_rollout_keys(tmp_path):
    model = CAIR("MlpPolicy", taught_pendulum(silent_every=4), learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(600, log_interval=1)
    import csv

    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    last = rows[-1]
    for key in [
        "train/teach_actor_loss",
        "train/teach_critic_loss",
        "train/teach_ent_coef",
        "train/teach_learning_rate",
        "train/actor_loss",
        "rollout/trust_mean",
        "rollout/feedback_rate",
        "rollout/feedback_positive_frac",
    ]:
        assert last.get(key) not in (None, ""), key
    assert float(last["rollout/feedback_rate"]) == pytest.approx(0.75, abs=0.01)
    assert float(last["train/teach_learning_rate"]) == pytest.approx(1e-3)
    assert float(last["train/learning_rate"]) == pytest.approx(3e-4)
    assert float(last["train/teach_ent_coef"]) == pytest.approx(0.1)
    assert 0.0 <= float(last["rollout/trust_mean"]) <= 0.9


class _EpisodeTrust(BaseCallback):
    """The mean trust over each episode's acting observations, measured independently of CAIR's logging."""

    def _init_callback(self) -> None:
        self.values: list[float] = []
        self.means: list[float] = []

    def _on_step(self) -> bool:
        # Called after env.step and before the transition is stored: _last_obs is the observation acted on,
        # and no gradient step has happened since the action was chosen.
        if self.model.num_timesteps > self.model.learning_starts:
            self.values.extend(self.model.trust(self.model._last_obs).ravel().tolist())
        if self.locals["dones"][0]:
            if self.values:
                self.means.append(float(np.mean(self.values)))
            self.values = []
        return True


def test_logged_trust_is_the_trust_acted_on(tmp_path):
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=3)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = _EpisodeTrust()
    model.learn(600, log_interval=1, callback=callback)  # Pendulum episodes are 200 steps: one log row each
    import csv

    with open(tmp_path / "progress.csv") as f:
        logged = [float(row["rollout/trust_mean"]) for row in csv.DictReader(f) if row.get("rollout/trust_mean")]
    assert len(logged) == len(callback.means) == 3
    np.testing.assert_allclose(logged, callback.means, rtol=1e-5)
    assert logged[-1] > 0  # the two actors disagree once trained on different signals


def test_callbacks_and_evaluate_policy(tmp_path):
    eval_env = make_vec_env(taught_pendulum, n_envs=1, seed=1)
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=0)
    callbacks = [
        EvalCallback(eval_env, eval_freq=200, n_eval_episodes=1, log_path=str(tmp_path), best_model_save_path=str(tmp_path)),
        CheckpointCallback(save_freq=200, save_path=str(tmp_path / "ckpt"), save_replay_buffer=True),
    ]
    model.learn(400, callback=callbacks, progress_bar=True)
    assert (tmp_path / "evaluations.npz").exists() and (tmp_path / "best_model.zip").exists()
    assert (tmp_path / "ckpt" / "rl_model_400_steps.zip").exists()
    assert (tmp_path / "ckpt" / "rl_model_replay_buffer_400_steps.pkl").exists()
    CAIR.load(tmp_path / "best_model.zip")
    mean_reward, _ = evaluate_policy(model, eval_env, n_eval_episodes=2)
    assert np.isfinite(mean_reward)


def test_vec_normalize_and_tensorboard(tmp_path):
    venv = VecNormalize(make_vec_env(taught_pendulum, n_envs=2, seed=0), gamma=0.99)
    model = CAIR(
        "MlpPolicy", venv, learning_starts=50, batch_size=32, policy_kwargs=SMALL, tensorboard_log=str(tmp_path), seed=0
    )
    model.learn(200, tb_log_name="cair_run")
    assert (tmp_path / "cair_run_1").is_dir()
    # Teach rewards are the raw feedback, never reward-normalized
    batch = model.teach_buffer.sample(64, env=venv)
    assert set(np.unique(batch.rewards.numpy())) <= {-1.0, 1.0}
    # Observations are stored unnormalized in both buffers
    assert np.abs(model.teach_buffer.observations[: model.teach_buffer.size()]).max() > 1.5  # theta_dot up to 8


def test_gsde():
    model = CAIR("MlpPolicy", taught_pendulum(), use_sde=True, learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(150)
    obs = np.stack([model.observation_space.sample() for _ in range(4)])
    assert model.trust(obs).shape == (4, 1)


def test_dict_observations():
    env = CallableTeacher(
        gym.wrappers.TransformObservation(
            gym.make("Pendulum-v1"),
            lambda o: {"angle": o[:2], "speed": o[2:]},
            gym.spaces.Dict({"angle": gym.spaces.Box(-1, 1, (2,)), "speed": gym.spaces.Box(-8, 8, (1,))}),
        ),
        lambda obs, action, reward, next_obs, terminated, info: 1 if action[0] * next_obs["speed"][0] > 0 else -1,
    )
    model = CAIR("MultiInputPolicy", env, learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(150)
    assert model.teach_buffer.size() == 150 and model._teach_n_updates > 0
    assert model.trust(env.observation_space.sample()).shape == (1, 1)


@pytest.mark.parametrize("ent_coef", ["auto", "auto_0.3", 0.05, "0.2"])
def test_teach_entropy_coefficient_follows_sac_s_rule(ent_coef):
    # SAC sets up its entropy coefficient inline in _setup_model; Teach's follows the same rule (teach_ent_coef
    # takes what ent_coef takes), checked here against SAC itself.
    from stable_baselines3 import SAC

    from sb3_cair.cair.teach_update import entropy_coefficient

    sac = SAC("MlpPolicy", "Pendulum-v1", ent_coef=ent_coef, learning_rate=7e-4, policy_kwargs=dict(SMALL), seed=0)
    log_ent_coef, optimizer, tensor = entropy_coefficient(ent_coef, sac.device, 7e-4)
    if getattr(sac, "log_ent_coef", None) is not None:
        assert tensor is None and th.equal(log_ent_coef.detach(), sac.log_ent_coef.detach())
        assert log_ent_coef.requires_grad and optimizer.defaults["lr"] == sac.ent_coef_optimizer.defaults["lr"]
    else:
        assert log_ent_coef is None and optimizer is None and th.equal(tensor, sac.ent_coef_tensor)
    model = CAIR("MlpPolicy", taught_pendulum(), teach_ent_coef=ent_coef, policy_kwargs=SMALL, seed=0)
    assert (model.teach_log_ent_coef is None) == (getattr(sac, "log_ent_coef", None) is None)
    with pytest.raises(ValueError, match="teach_ent_coef must be 'auto'"):
        CAIR("MlpPolicy", taught_pendulum(), teach_ent_coef="lots", policy_kwargs=SMALL)


def test_teach_trains_with_every_attribute_sac_s_train_reads_swapped_or_shared():
    # Teach's update is SAC's own train() with Env's attributes swapped for Teach's. If a stable-baselines3 release
    # renames or adds an attribute train() reads, this fails, instead of Teach silently training with Env's value.
    import ast
    import inspect
    import textwrap

    from stable_baselines3 import SAC

    from sb3_cair.cair.teach_update import SHARED_WITH_TEACH, TEACH_COUNTERPARTS

    def read(function):
        tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
        return {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute) and getattr(n.value, "id", "") == "self"}

    used = read(SAC.train) | read(SAC._update_learning_rate)
    swapped = set(TEACH_COUNTERPARTS)
    assert used - swapped - set(SHARED_WITH_TEACH) == set()  # nothing read that neither swaps nor is meant to share
    assert swapped - used == set()  # nothing swapped that train() no longer reads
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=0, batch_size=8, policy_kwargs=SMALL, seed=0)
    del model.teach_target_entropy  # as if a release had renamed it: the swap says so
    with pytest.raises(AttributeError, match="renamed them"), model._teach_learner():
        pass
