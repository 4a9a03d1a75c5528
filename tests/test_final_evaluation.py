"""The final evaluation: 100 fresh episodes with a Wilson interval (sb3_cair.common.evaluation, sb3_cair.train
--final-eval-episodes, benchmarks/final_eval.py)."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cair import CAIR
from sb3_cair.common.evaluation import FINAL_EVALUATION_STEP, final_evaluation, wilson_interval
from tests.conftest import SMALL, taught_pendulum
from tests.test_zoo import ENV, run, train

ROOT = Path(__file__).resolve().parents[1]


class Upright(gym.Wrapper):
    """Pendulum with a success: the pole near upright at the episode's last step."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["is_success"] = float(obs[0] > 0.9)
        info["height"] = float(obs[0])
        return obs, reward, terminated, truncated, info


def upright_env():
    return DummyVecEnv([lambda: Upright(taught_pendulum())])


def test_wilson_interval():
    low, high = wilson_interval(6, 20)
    assert low == pytest.approx(0.1455, abs=1e-4) and high == pytest.approx(0.5190, abs=1e-4)
    low, high = wilson_interval(0, 100)  # zero successes still bound the rate above 0
    assert low == pytest.approx(0.0, abs=1e-12) and 0.03 < high < 0.04
    assert all(np.isnan(wilson_interval(0, 0)))
    # 100 episodes tell 0.3 from 0.5, 10 do not
    assert wilson_interval(30, 100)[1] < wilson_interval(50, 100)[0]
    assert wilson_interval(3, 10)[1] > wilson_interval(5, 10)[0]


def test_cair_is_evaluated_as_it_acts_and_each_learner_alone_on_the_same_resets():
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(150)
    found = final_evaluation(model, upright_env(), n_episodes=3, info_keys=("is_success", "height"))
    assert set(found) == {"policy", "env", "teach"}
    for result in found.values():
        assert result["episodes"] == 3 and 0 <= result["successes"] <= 3
        assert result["success_rate"] == result["successes"] / 3 and "is_success" not in result
        low, high = result["wilson_95"]
        assert low <= result["success_rate"] <= high and -1.0 <= result["height"] <= 1.0
    assert found["env"]["mean_return"] != found["teach"]["mean_return"]
    # the same resets each time (seeded from the model's seed): a second evaluation repeats the first
    assert final_evaluation(model, upright_env(), n_episodes=3, info_keys=("height",)) == found
    # with no trust CAIR acts as Env's actor: the same episodes, the same results
    model.policy.kappa = 0.0
    no_trust = final_evaluation(model, upright_env(), n_episodes=3)
    assert no_trust["policy"]["mean_return"] == no_trust["env"]["mean_return"]
    with pytest.raises(ValueError, match="n_episodes must be at least 1"):
        final_evaluation(model, upright_env(), n_episodes=0)


def test_a_single_learner_is_evaluated_as_it_acts():
    model = SAC("MlpPolicy", "Pendulum-v1", learning_starts=50, batch_size=32, policy_kwargs=SMALL, seed=3)
    found = final_evaluation(model, upright_env(), n_episodes=2)
    assert list(found) == ["policy"] and found["policy"]["episodes"] == 2 and "success_rate" in found["policy"]


def test_training_writes_the_final_evaluation_and_final_eval_py_reads_or_makes_it(tmp_path):
    cell = tmp_path / "results" / "rpmb" / "cair-push" / "seed_1"
    cell.mkdir(parents=True)
    extra = ["--final-eval-episodes", "3", "-params", "learning_starts:100", "batch_size:32"]
    out = train(cell, "cair", "RobotPushMultiReach-v0", *extra, n=200).stdout
    assert "Final evaluation (3 episodes)" in out
    [written] = cell.glob("logs/cair/RobotPushMultiReach-v0_1/final_evaluation.json")
    record = json.loads(written.read_text())
    assert record["resets"] == f"restart_seed(1, {FINAL_EVALUATION_STEP})" and record["num_timesteps"] == 200
    for learner in ("policy", "env", "teach"):
        assert record[learner]["episodes"] == 3 and {"success_rate", "wilson_95", "ball_off_table"} <= set(record[learner])
    # the benchmark script: a done cell with its own final evaluation is left as it is; without one, it makes one
    (cell / "cell.json").write_text(json.dumps({"status": "done", "seed": 1, "row": {"algo": "cair", "task": "rpmb"}}))
    script = [sys.executable, "benchmarks/final_eval.py", str(tmp_path / "results"), "--episodes", "3"]
    result = subprocess.run(script, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300, check=True)
    assert "has one" in result.stdout and not (cell / "final_evaluation.json").exists()
    written.unlink()
    result = subprocess.run(script, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300, check=True)
    again = json.loads((cell / "final_evaluation.json").read_text())
    # the same model on the same resets: the script's evaluation is the training's
    for key in ("resets", "num_timesteps", "policy", "env", "teach"):
        assert again[key] == record[key], key
    assert again["command"].startswith("python benchmarks/final_eval.py") and again["code"]


def test_a_normalized_run_is_evaluated_with_its_own_statistics(tmp_path):
    cell = tmp_path / "rpmb" / "sac-norm" / "seed_1"
    cell.mkdir(parents=True)
    train(cell, "sac", "RobotPushMultiReach-v0", "-conf", "sac", "--final-eval-episodes", "3",
          "-params", "learning_starts:50", "batch_size:32", "normalize:True", n=150)  # fmt: skip
    [written] = cell.glob("logs/sac/*/final_evaluation.json")
    assert list(cell.glob("logs/sac/*/*/vecnormalize.pkl"))
    record = json.loads(written.read_text())
    written.unlink()
    (cell / "cell.json").write_text(json.dumps({"status": "done", "seed": 1, "row": {"algo": "sac", "task": "rpmb"}}))
    script = [sys.executable, "benchmarks/final_eval.py", str(cell), "--episodes", "3"]
    subprocess.run(script, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300, check=True)
    again = json.loads((cell / "final_evaluation.json").read_text())
    assert set(record) >= {"policy"} and "env" not in record and again["policy"] == record["policy"]


def test_bad_final_eval_episodes_is_a_clear_error(tmp_path):
    args = ["-m", "sb3_cair.train", "--algo", "sac", "--env", "Pendulum-v1", "-n", "10", "--final-eval-episodes", "-1"]
    result = run(args, tmp_path, check=False)
    assert result.returncode == 2 and "--final-eval-episodes must be 0 (none) or more, got -1" in result.stderr
    assert not (tmp_path / "logs").exists()  # refused before anything ran
