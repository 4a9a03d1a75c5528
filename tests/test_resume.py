"""A run killed with SIGKILL resumes from its last checkpoint as a run that saved and loaded there would."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_cair import CAIR
from sb3_cair.common.checkpoints import AtomicCheckpointCallback, latest_checkpoint, load_latest_checkpoint
from tests.conftest import SMALL, taught_pendulum

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = dict(learning_starts=50, batch_size=32, teach_ent_coef="auto", policy_kwargs=SMALL, seed=0)

CHILD = textwrap.dedent(
    """
    import sys
    import torch as th
    sys.path.insert(0, sys.argv[2])
    from sb3_cair import CAIR
    from sb3_cair.common.checkpoints import AtomicCheckpointCallback
    from tests.conftest import SMALL, taught_pendulum

    th.set_num_threads(1)
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=50, batch_size=32, teach_ent_coef="auto",
                 policy_kwargs=SMALL, seed=0)
    model.learn(100_000, callback=AtomicCheckpointCallback(100, sys.argv[1], keep_last=None))  # killed long before
    """
)


def _state(model: CAIR) -> dict[str, th.Tensor]:
    """Every tensor that decides what the model does next: networks, optimizers, entropy coefficients."""
    params, variables = model.get_parameters(), model._get_torch_save_params()[1]
    flat = {f"{part}.{name}": value for part, tensors in params.items() for name, value in _flatten(tensors)}
    for name in variables:
        flat[name] = model.__getattribute__(name)
    return flat


def _flatten(tree, prefix=""):
    if isinstance(tree, th.Tensor):
        yield prefix, tree
    elif isinstance(tree, dict):
        for key, value in tree.items():
            yield from _flatten(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            yield from _flatten(value, f"{prefix}.{i}")


def _continue(model: CAIR, steps: int = 120) -> CAIR:
    model.set_random_seed(7)
    return model.learn(steps, reset_num_timesteps=False)


@pytest.mark.expensive
def test_killed_run_resumes_as_a_saved_and_loaded_one(tmp_path):
    folder = tmp_path / "checkpoints"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(folder), str(ROOT)],
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.time() + 240
        while time.time() < deadline:
            checkpoint = latest_checkpoint(folder)
            if checkpoint is not None and checkpoint["num_timesteps"] >= 300:
                break
            assert child.poll() is None, child.stdout.read().decode()[-3000:]  # type: ignore[union-attr]
            time.sleep(0.05)
        else:
            raise AssertionError("no checkpoint at 300 steps within 4 minutes")
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    assert child.returncode == -signal.SIGKILL

    checkpoint = latest_checkpoint(folder)  # whatever the kill interrupted, the manifest names a whole checkpoint
    assert checkpoint is not None and checkpoint["num_timesteps"] % 100 == 0
    k = checkpoint["num_timesteps"]
    resumed = load_latest_checkpoint(folder, env=taught_pendulum())
    assert resumed.num_timesteps == k

    # The same run, uninterrupted to step k, saved and loaded there.
    reference = CAIR("MlpPolicy", taught_pendulum(), **SETTINGS)
    reference.learn(k)
    reference.save(tmp_path / "ref")
    reference.save_replay_buffer(tmp_path / "ref_buffers.pkl")
    reloaded = CAIR.load(tmp_path / "ref", env=taught_pendulum())
    reloaded.load_replay_buffer(tmp_path / "ref_buffers.pkl")

    # Everything stored up to the checkpoint came back: both buffers, the recent transitions, the counters.
    for name in ("replay_buffer", "teach_buffer"):
        a, b = getattr(resumed, name), getattr(reloaded, name)
        assert a.size() == b.size() > 0
        for field in ("observations", "actions", "rewards", "dones"):
            np.testing.assert_array_equal(getattr(a, field)[: a.size()], getattr(b, field)[: b.size()])
    assert [len(r) for r in resumed._recent] == [len(r) for r in reloaded._recent]
    for counter in ("num_timesteps", "_n_updates", "_teach_n_updates", "_episode_num"):
        assert getattr(resumed, counter) == getattr(reloaded, counter), counter
    assert vars(resumed._teach_schedule) == vars(reloaded._teach_schedule)
    before = _state(resumed)
    for name, value in _state(reloaded).items():
        assert th.equal(before[name], value), name

    # Continued with the same seed, the two stay identical, bit for bit.
    _continue(resumed)
    _continue(reloaded)
    after = _state(resumed)
    for name, value in _state(reloaded).items():
        assert th.equal(after[name], value), name
    assert resumed.teach_buffer.size() == reloaded.teach_buffer.size()


def test_checkpoint_files_and_manifest(tmp_path):
    model = CAIR("MlpPolicy", taught_pendulum(), **SETTINGS)
    callback = AtomicCheckpointCallback(40, tmp_path, keep_last=2)
    model.learn(200, callback=callback)
    manifest = json.loads((tmp_path / "cair_latest.json").read_text())
    assert manifest["num_timesteps"] == 160  # between collection rounds: 40, 80, ..., 160 (200 is the end)
    assert manifest["algo"] == "sb3_cair.cair.cair:CAIR"  # load_latest_checkpoint needs no algo=
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        ["cair_latest.json", "cair_120_steps.zip", "cair_160_steps.zip"]
        + ["cair_replay_buffer_120_steps.pkl", "cair_replay_buffer_160_steps.pkl"]
    ), names  # no temporary file left, older checkpoints deleted
    loaded = load_latest_checkpoint(tmp_path, env=taught_pendulum())
    assert loaded.num_timesteps == 160 and loaded.replay_buffer.size() == 160
    # A resumed model's next checkpoint is the next multiple of save_freq.
    loaded.learn(100, callback=AtomicCheckpointCallback(40, tmp_path, keep_last=None), reset_num_timesteps=False)
    assert json.loads((tmp_path / "cair_latest.json").read_text())["num_timesteps"] == 240


def test_bad_checkpoint_folders_say_what_is_wrong(tmp_path):
    assert latest_checkpoint(tmp_path) is None and load_latest_checkpoint(tmp_path) is None
    (tmp_path / "cair_latest.json").write_text("not json")
    with pytest.raises(ValueError, match="not a checkpoint manifest"):
        latest_checkpoint(tmp_path)
    (tmp_path / "cair_latest.json").write_text(json.dumps({"num_timesteps": 5, "model": "gone.zip"}))
    with pytest.raises(ValueError, match="not a checkpoint manifest"):
        latest_checkpoint(tmp_path)
    record = {"num_timesteps": 5, "model": "gone.zip", "replay_buffer": None, "vecnormalize": None}
    (tmp_path / "cair_latest.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match="not there"):
        latest_checkpoint(tmp_path)
    (tmp_path / "gone.zip").write_text("")
    with pytest.raises(ValueError, match="does not record which algorithm"):  # an older manifest: algo= needed
        load_latest_checkpoint(tmp_path)
    for algo, match in (("os:path", "not a Stable-Baselines3 algorithm"), ("no_such_module:X", "cannot be imported"),
                        (7, "module:Class")):  # fmt: skip
        (tmp_path / "cair_latest.json").write_text(json.dumps({**record, "algo": algo}))
        with pytest.raises(ValueError, match=match):
            load_latest_checkpoint(tmp_path)
    with pytest.raises(ValueError, match="save_freq"):
        AtomicCheckpointCallback(0, tmp_path)
    with pytest.raises(ValueError, match="keep_last"):
        AtomicCheckpointCallback(10, tmp_path, keep_last=0)


@pytest.mark.parametrize("n_envs", [1, 2])
def test_a_run_resumed_between_two_rollouts_evaluates_at_the_steps_of_one_that_went_through(tmp_path, n_envs):
    # BipedalWalker-v3's entries collect 64 steps a rollout and checkpoints fall between rollouts (at 50,048 steps):
    # the evaluations must stay on the multiples of eval_freq, and the last one must be made.
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_cair.common.evaluation import InfoEvalCallback

    def timesteps(model, steps, folder):
        callback = InfoEvalCallback(make_vec_env("Pendulum-v1", 1, seed=1), eval_freq=100 // n_envs,  # per call, as the zoo
                                    n_eval_episodes=1, log_path=str(folder), eval_seed=0)  # fmt: skip
        model.learn(steps, callback=callback, reset_num_timesteps=False)
        return [int(t) for t in np.load(folder / "evaluations.npz")["timesteps"]]

    def model():
        return SAC("MlpPolicy", make_vec_env("Pendulum-v1", n_envs, seed=0), train_freq=16, learning_starts=10_000,
                   policy_kwargs=dict(net_arch=[8]), seed=0)  # fmt: skip

    assert timesteps(model(), 400, tmp_path / "through") == [100, 200, 300, 400]
    resumed = model()
    resumed.learn(150)  # whole rollouts only: it stops at 160 steps
    assert resumed.num_timesteps == 160
    assert timesteps(resumed, 240, tmp_path / "resumed") == [200, 300, 400]


def _walk(env, seed: int, actions: np.ndarray) -> np.ndarray:
    """The observations of one seeded episode of BipedalWalker-v3 played with ``actions``."""
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for action in actions:
        obs, _, terminated, truncated, _ = env.step(action)
        seen.append(obs)
        if terminated or truncated:
            break
    return np.array(seen)


def test_fresh_physics_gives_a_used_bipedal_walker_the_episodes_of_a_new_one():
    # BipedalWalker keeps one Box2D world for its whole life: after some play, the same seed and actions can give
    # another episode than a new environment's. fresh_physics makes it play the new one's, as restart points and
    # seeded evaluations need.
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_cair.common.checkpoints import fresh_physics

    used = gym.make("BipedalWalker-v3")
    used.reset(seed=1)
    used.action_space.seed(1)
    for _ in range(300):
        _, _, terminated, truncated, _ = used.step(used.action_space.sample())
        if terminated or truncated:
            used.reset()
    vec_env = DummyVecEnv([lambda: used])
    rng = np.random.default_rng(0)
    drifted, renewed = [], []
    for seed in range(10):
        actions = rng.uniform(-0.5, 0.5, (200, 4)).astype(np.float32)
        new = _walk(gym.make("BipedalWalker-v3"), seed, actions)
        drifted.append(not np.array_equal(_walk(used, seed, actions), new))
        assert fresh_physics(vec_env) == 1
        renewed.append(not np.array_equal(_walk(used, seed, actions), new))
    assert not any(renewed), renewed
    # What fresh_physics is for: without it some episodes drift (if none does, Gymnasium's BipedalWalker has
    # stopped keeping its world's history, and fresh_physics is no longer needed).
    assert any(drifted), "no episode drifted without fresh_physics"
    assert fresh_physics(DummyVecEnv([lambda: gym.make("Pendulum-v1")])) == 0  # other envs are left as they are


@pytest.mark.expensive
def test_a_run_resumed_on_bipedal_walker_makes_the_steps_and_evaluations_of_one_that_ran_through(tmp_path):
    # sb3_cair.train --exact-resume on Box2D: before fresh_physics the resumed run drifted 88 steps after the
    # checkpoint (same seed, same actions, another next observation).
    from stable_baselines3.common.save_util import load_from_pkl

    common = ["-m", "sb3_cair.train", "--algo", "td3", "--env", "BipedalWalker-v3", "-n", "1600", "--eval-freq", "500",
              "--eval-episodes", "1", "--n-eval-envs", "1", "--seed", "4", "--num-threads", "1", "--verbose", "0",
              "--save-freq", "500", "--save-replay-buffer", "--exact-resume", "--keep-checkpoints", "10"]  # fmt: skip
    params = ["-params", "learning_starts:200", "policy_kwargs:dict(net_arch=[32, 32])"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, *common, "-f", "through", *params], cwd=tmp_path, env=env, check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    through = tmp_path / "through" / "td3" / "BipedalWalker-v3_1"
    subprocess.run([sys.executable, *common, "-f", "resumed", "--trained-agent", str(through / "rl_model_1000_steps.zip"),
                    *params], cwd=tmp_path, env=env, check=True, stdout=subprocess.DEVNULL)  # fmt: skip
    resumed = tmp_path / "resumed" / "td3" / "BipedalWalker-v3_1"
    a, b = (load_from_pkl(folder / "replay_buffer.pkl") for folder in (through, resumed))
    assert a.size() == b.size() == 1600
    for key in ("observations", "actions", "rewards", "next_observations", "dones"):
        np.testing.assert_array_equal(getattr(a, key)[:1600], getattr(b, key)[:1600], err_msg=key)
    with np.load(through / "evaluations.npz") as x, np.load(resumed / "evaluations.npz") as y:
        assert list(x["timesteps"]) == list(y["timesteps"]) == [500, 1000, 1500]
        np.testing.assert_array_equal(x["results"], y["results"])


def test_fresh_physics_warns_where_it_cannot_renew_the_worlds():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from sb3_cair.common.checkpoints import fresh_physics

    env = make_vec_env("BipedalWalker-v3", 2, vec_env_cls=SubprocVecEnv)
    try:
        with pytest.warns(UserWarning, match="cannot be renewed.*--vec-env dummy"):
            assert fresh_physics(env) == 0
    finally:
        env.close()


def test_load_latest_checkpoint_goes_on_from_a_restart_point_on_a_new_physics_world(tmp_path):
    # The library's resume path, as sb3_cair.train's: reseeded and, on BipedalWalker, a new Box2D world.
    from stable_baselines3 import TD3
    from stable_baselines3.common.env_util import make_vec_env

    model = TD3("MlpPolicy", make_vec_env("BipedalWalker-v3", 1, seed=0), policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(60, callback=AtomicCheckpointCallback(50, tmp_path, restart=True))
    env = make_vec_env("BipedalWalker-v3", 1, seed=0)
    env.reset()
    world = env.envs[0].unwrapped.world
    resumed = load_latest_checkpoint(tmp_path, env=env)
    assert resumed.num_timesteps == 50 and env.envs[0].unwrapped.world is not world


def test_fresh_physics_without_box2d_leaves_every_env_alone(monkeypatch):
    # Gymnasium raises its own DependencyNotInstalled (not an ImportError) when Box2D is missing.
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_cair.common.checkpoints import fresh_physics

    monkeypatch.setitem(sys.modules, "Box2D", None)
    monkeypatch.delitem(sys.modules, "gymnasium.envs.box2d.bipedal_walker", raising=False)  # imported or not
    assert fresh_physics(make_vec_env("Pendulum-v1", 1)) == 0
