"""rl-zoo3 integration, tested as the zoo tests itself: the train / enjoy scripts in subprocesses."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml

from sb3_cair.zoo import HYPERPARAMS_DIR, check_env_wrappers, resolve_conf_file

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run(args, cwd, timeout=300, check=True):
    result = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout, check=False
    )
    if check and result.returncode != 0:
        raise AssertionError(f"{' '.join(args)} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result


def train(tmp_path, algo, env_id, *extra, n=300):
    return run(
        [
            "-m",
            "sb3_cair.train",
            "--algo",
            algo,
            "--env",
            env_id,
            "-n",
            str(n),
            "-f",
            "logs",
            "--seed",
            "1",
            "--eval-freq",
            "-1",
            *extra,
        ],
        tmp_path,
    )


def entries(conf):
    """The env ids of a shipped file, without reading B's twins (test_reading_b_entries_are_reading_a_s: the same)."""
    return [env_id for env_id in yaml.safe_load((HYPERPARAMS_DIR / conf).read_text()) if "Reach" not in env_id]


RUNS = (
    [("cair", env_id, None) for env_id in entries("cair.yml")]
    + [("cair", "RobotPushMulti-v0", variant) for variant in ["cair_pg", "cair_noisy", "cair_sparse", "cair_oracle"]]
    + [("cair", "RobotPushMultiReach-v0", "cair_goalpush"), ("cair", "RobotPushMultiReachGoal-v0", "cair_her")]
    + [("cair", "RobotPushMultiReach-v0", "cair_stops"), ("cair", "BipedalWalker-v3", "cair_stops")]
    + [("cair", env_id, "cair_paper") for env_id in entries("cair_paper.yml")]
    + [("sac", "RobotPushMulti-v0", None), ("td3", "RobotPushMulti-v0", None), ("sac", "RobotPushMultiGoal-v0", None)]
    + [("sac", "RobotPushMultiGoal-v0", "sac_her6"), ("dqn", "RobotPushMultiDiscrete-v0", None)]
    + [("dqn_tamer", "RobotPushMultiDiscrete-v0", conf) for conf in [None, "dqn_tamer_superhuman", "dqn_tamer_pg"]]
    + [("dqn_tamer", "RobotPushMultiReachDiscrete-v0", "dqn_tamer_distilled")]
    + [("dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer_distilled_superhuman")]
    + [("deep_tamer", "RobotPushMultiDiscrete-v0", None)]
)


@pytest.mark.expensive
@pytest.mark.parametrize("algo, env_id, conf", RUNS)
def test_train_every_entry(tmp_path, algo, env_id, conf):
    extra = ["-conf", conf] if conf else []
    train(tmp_path, algo, env_id, *extra)
    run_dir = tmp_path / "logs" / algo / f"{env_id}_1"
    assert (run_dir / f"{env_id}.zip").exists()
    saved = (run_dir / env_id / "config.yml").read_text()  # the zoo writes it with python tags
    if algo in ("cair", "dqn_tamer", "deep_tamer"):
        assert "env_wrapper" in saved and "sb3_cair.teachers" in saved


@pytest.mark.expensive
def test_enjoy_a_dqn_tamer_model(tmp_path):
    train(tmp_path, "dqn_tamer", "RobotPushMultiDiscrete-v0", "-params", "learning_starts:100", "batch_size:64")
    result = run(
        ["-m", "sb3_cair.enjoy", "--algo", "dqn_tamer", "--env", "RobotPushMultiDiscrete-v0", "-f", "logs", "--no-render",
         "-n", "150"],
        tmp_path,
    )  # fmt: skip
    assert "Mean reward" in result.stdout or "Episode Reward" in result.stdout


@pytest.mark.expensive
def test_enjoy_saved_model(tmp_path):
    train(tmp_path, "cair", "RobotPushMulti-v0", "-params", "learning_starts:100", "batch_size:64")
    result = run(
        ["-m", "sb3_cair.enjoy", "--algo", "cair", "--env", "RobotPushMulti-v0", "-f", "logs", "--no-render", "-n", "150"],
        tmp_path,
    )
    assert "Mean reward" in result.stdout or "Episode Reward" in result.stdout


@pytest.mark.expensive
def test_record_video_writes_a_gif_too(tmp_path):
    from PIL import Image

    train(tmp_path, "cair", "Pendulum-v1", "-params", "learning_starts:100", "batch_size:64")
    run(["-m", "sb3_cair.record_video", "--algo", "cair", "--env", "Pendulum-v1", "-f", "logs", "-n", "40",
         "-o", "videos", "--gif", "pendulum.gif"], tmp_path)  # fmt: skip
    assert list((tmp_path / "videos").glob("*.mp4"))
    with Image.open(tmp_path / "pendulum.gif") as gif:
        assert gif.n_frames >= 15 and gif.width <= 320  # every second frame of the video, at most 320 wide
    before = set((tmp_path / "videos").glob("*.mp4"))
    run(["-m", "sb3_cair.record_video", "--algo", "cair", "--env", "Pendulum-v1", "-f", "logs", "-n", "20"], tmp_path)
    assert set((tmp_path / "videos").glob("*.mp4")) > before  # without -o: videos/ here, not inside the model's folder
    assert not list((tmp_path / "logs").glob("**/*.mp4"))
    result = run(["-m", "sb3_cair.record_video", "--algo", "cair", "--env", "Pendulum-v1", "-f", "logs", "--gif"],
                 tmp_path, check=False)  # fmt: skip
    assert result.returncode != 0 and "--gif takes the path" in result.stderr


@pytest.mark.expensive
def test_trained_agent_continues_with_the_yaml_kappa(tmp_path):
    train(tmp_path, "cair", "Pendulum-v1", "-params", "learning_starts:100", "batch_size:64")
    first = tmp_path / "logs" / "cair" / "Pendulum-v1_1" / "Pendulum-v1.zip"
    train(tmp_path, "cair", "Pendulum-v1", "--trained-agent", str(first), "-params", "kappa:0.3", "trust:'reference'")
    from sb3_cair import CAIR

    continued = CAIR.load(tmp_path / "logs" / "cair" / "Pendulum-v1_2" / "Pendulum-v1.zip")
    assert continued.kappa == 0.3 and continued.policy.trust_measure == "reference"


OPTIMIZE = [
    "-optimize", "--n-jobs", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1",
    "--eval-episodes", "1", "--no-optim-plots", "-params", "learning_starts:100",
]  # fmt: skip


@pytest.mark.expensive
def test_optimize_two_trials(tmp_path):
    train(tmp_path, "cair", "Pendulum-v1", *OPTIMIZE, "--n-trials", "2", n=300)
    assert list((tmp_path / "logs" / "cair").glob("report_Pendulum-v1_2-trials-300-random-none_*.csv"))


@pytest.mark.expensive
def test_two_workers_share_one_study(tmp_path):
    storage = str(tmp_path / "cair_study.log")  # an optuna journal file (the zoo's --storage *.log)
    args = [sys.executable, "-m", "sb3_cair.train", "--algo", "cair", "--env", "Pendulum-v1", "-n", "300", "-f", "logs",
            *OPTIMIZE, "--n-trials", "1", "--storage", storage, "--study-name", "cair-shared"]  # fmt: skip
    workers = [
        subprocess.Popen(
            [*args, "--seed", str(seed)], cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for seed in (1, 2)
    ]
    outputs = [w.communicate(timeout=300)[0] for w in workers]
    assert all(w.returncode == 0 for w in workers), "\n".join(o[-2000:] for o in outputs)
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(study_name="cair-shared", storage=JournalStorage(JournalFileBackend(storage)))
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2 and {"kappa", "teach_learning_rate"} <= set(complete[0].params)


def test_conf_file_resolution(tmp_path):
    assert resolve_conf_file("cair", "RobotPushMulti-v0", None) == str(HYPERPARAMS_DIR / "cair.yml")
    assert resolve_conf_file("cair", "MountainCarContinuous-v0", None) == str(HYPERPARAMS_DIR / "cair.yml")
    assert resolve_conf_file("sac", "RobotPushMulti-v0", None) == str(HYPERPARAMS_DIR / "sac.yml")
    assert resolve_conf_file("sac", "BipedalWalker-v3", None) is None  # the zoo's own tuned entry
    assert resolve_conf_file("cair", "RobotPushMulti-v0", "cair_pg") == str(HYPERPARAMS_DIR / "cair_pg.yml")
    own = tmp_path / "mine.yml"
    own.write_text("Pendulum-v1: {policy: MlpPolicy}\n")
    assert resolve_conf_file("cair", "Pendulum-v1", str(own)) == str(own)
    with pytest.raises(ValueError, match="shipped files"):
        resolve_conf_file("cair", "RobotPushMulti-v0", "cair_nope")


def test_shipped_setting_differs_from_the_paper_only_where_documented():
    shipped, paper = (yaml.safe_load((HYPERPARAMS_DIR / f).read_text()) for f in ("cair.yml", "cair_paper.yml"))
    assert set(paper) == {"RobotPushMulti-v0", "RobotPushMultiReach-v0", "BipedalWalker-v3"}

    def differing(env_id):
        old, new = paper[env_id], shipped[env_id]
        return {k: (old.get(k), new.get(k)) for k in set(old) | set(new) if old.get(k) != new.get(k)}

    assert differing("RobotPushMulti-v0") == {
        "teach_bc_coef": (None, 0.4),
        # issue 49: Env learns from the blend's data (LayerNorm in the critics, Env's episodes; 64x64 networks)
        "env_episode_share": (None, 0.25),
        "policy_kwargs": ("dict(net_arch=[256, 256])", "dict(net_arch=[64, 64], critic_layer_norm=True)"),
    }
    assert differing("BipedalWalker-v3") == {
        "use_sde": (True, None),
        "policy_kwargs": ("dict(log_std_init=-3, net_arch=[400, 300], use_expln=True)", "dict(net_arch=[400, 300])"),
    }
    # The teacher variants keep the shipped learners: only the teacher differs.
    for variant in ["cair_pg", "cair_goalpush", "cair_noisy", "cair_sparse", "cair_oracle"]:
        entry = yaml.safe_load((HYPERPARAMS_DIR / f"{variant}.yml").read_text())["RobotPushMulti-v0"]
        assert {k: v for k, v in entry.items() if k != "env_wrapper"} == {
            k: v for k, v in shipped["RobotPushMulti-v0"].items() if k != "env_wrapper"
        }, variant
        assert entry["env_wrapper"] != shipped["RobotPushMulti-v0"]["env_wrapper"]


def test_reading_b_entries_are_reading_a_s():
    # Every shipped Robot Push Multi entry runs both readings with the same settings (the rule of the issue on the
    # two readings): the reading-B id is the same entry, and every entry records the ball beside success.
    twins = {"RobotPushMulti-v0": "RobotPushMultiReach-v0", "RobotPushMultiGoal-v0": "RobotPushMultiReachGoal-v0",
             "RobotPushMultiDiscrete-v0": "RobotPushMultiReachDiscrete-v0"}  # fmt: skip
    checked = 0
    for path in sorted(HYPERPARAMS_DIR.glob("*.yml")):
        entries = yaml.safe_load(path.read_text())
        for a, b in twins.items():
            if a in entries:
                assert entries.get(b) == entries[a], f"{path.name}: {b}"
                assert "ball_off_table" in entries[a]["monitor_kwargs"], f"{path.name}: {a}"
                checked += 1
    assert checked >= 15


def test_train_takes_the_resume_options_and_checks_them(tmp_path):
    result = run(["-m", "sb3_cair.train", "--algo", "sac", "--env", "Pendulum-v1", "--keep-checkpoints", "0"], tmp_path,
                 check=False)  # fmt: skip
    assert result.returncode == 2 and "--keep-checkpoints must be at least 1" in result.stderr


def test_repo_hyperparams_are_the_shipped_ones():
    top = os.path.join(os.path.dirname(__file__), "..", "hyperparams")
    assert os.path.samefile(os.path.join(top, "cair.yml"), HYPERPARAMS_DIR / "cair.yml")


def test_bad_teacher_path_and_kwargs_fail_before_training(tmp_path):
    bad_path = tmp_path / "bad_path.yml"
    bad_path.write_text("Pendulum-v1:\n  policy: MlpPolicy\n  env_wrapper:\n    - sb3_cair.teachers.NoSuchTeacher\n")
    with pytest.raises(ValueError, match="cannot be imported"):
        check_env_wrappers(str(bad_path), "Pendulum-v1")
    bad_kwargs = tmp_path / "bad_kwargs.yml"
    bad_kwargs.write_text(
        "Pendulum-v1:\n  policy: MlpPolicy\n  env_wrapper:\n    - sb3_cair.teachers.PendulumTeacher\n"
        "    - sb3_cair.teachers.NoisyFeedback:\n        flip_chance: 0.1\n"
    )
    with pytest.raises(ValueError, match="bad keyword arguments"):
        check_env_wrappers(str(bad_kwargs), "Pendulum-v1")
    command = ["-m", "sb3_cair.train", "--algo", "cair", "--env", "Pendulum-v1", "-n", "100", "-conf", str(bad_kwargs)]
    result = run(command, tmp_path, check=False)
    assert result.returncode != 0 and "flip_chance" in result.stderr and "Log path" not in result.stdout


def test_the_options_that_lost_train_as_cair_handover_and_cair_says_where_they_went(tmp_path):
    params = ["-params", "env_bc_coef:0.4", "learning_starts:50", "batch_size:32"]
    command = ["-m", "sb3_cair.train", "--algo", "cair", "--env", "RobotPushMultiReach-v0", "-n", "60", *params]
    result = run(command, tmp_path, check=False)
    assert result.returncode != 0 and "env_bc_coef lost in the benchmarks" in result.stderr
    assert "--algo cair_handover" in result.stderr and not (tmp_path / "logs").exists()
    out = train(tmp_path, "cair_handover", "RobotPushMultiReach-v0", *params, n=60).stdout  # CAIR's entry, with it
    # the banner and config.yml say the run's budget (-n 60), not the entry's n_timesteps
    assert "('n_timesteps', 60)" in out and "100000" not in out.split("('n_timesteps'")[1][:20]
    config = (tmp_path / "logs/cair_handover/RobotPushMultiReach-v0_1/RobotPushMultiReach-v0/config.yml").read_text()
    assert "- n_timesteps\n    - 60\n" in config
    [saved] = tmp_path.glob("logs/cair_handover/RobotPushMultiReach-v0_1/RobotPushMultiReach-v0.zip")
    from sb3_cair.experimental import HandoverCAIR

    model = HandoverCAIR.load(saved, buffer_size=1, teach_buffer_size=1)
    assert model.env_bc_coef == 0.4 and model.teach_bc_coef == 0.4  # (cair.yml's entry)


def test_cair_without_teacher_gets_cairs_own_error(tmp_path):
    conf = tmp_path / "no_teacher.yml"
    conf.write_text("Pendulum-v1:\n  policy: MlpPolicy\n  n_timesteps: 100\n")
    result = run(
        ["-m", "sb3_cair.train", "--algo", "cair", "--env", "Pendulum-v1", "-conf", str(conf), "-f", "logs"],
        tmp_path,
        check=False,
    )
    assert result.returncode != 0 and "sb3_cair.teachers" in result.stderr and "ValueError" in result.stderr


@pytest.mark.expensive
def test_zoo_run_killed_and_resumed_from_its_checkpoint(tmp_path):
    """--save-freq with --save-replay-buffer, SIGKILL, then --trained-agent <checkpoint>: the resumed run has the
    transitions from before the kill, goes on counting steps from the checkpoint and stops at the same -n."""
    import signal
    import time

    from stable_baselines3.common.save_util import load_from_pkl

    from sb3_cair import CAIR
    from sb3_cair.common.checkpoints import latest_checkpoint

    params = ["-params", "learning_starts:50", "batch_size:32", "policy_kwargs:dict(net_arch=[32, 32])"]
    args = ["-m", "sb3_cair.train", "--algo", "cair", "--env", "Pendulum-v1", "-f", "logs", "--seed", "1",
            "--eval-freq", "-1", "--save-freq", "100", "--save-replay-buffer", *params]  # fmt: skip
    child = subprocess.Popen([sys.executable, *args, "-n", "100000"], cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL)
    folder = tmp_path / "logs" / "cair" / "Pendulum-v1_1"
    try:
        deadline = time.time() + 240
        while (latest_checkpoint(folder, "rl_model") or {}).get("num_timesteps", 0) < 300:
            assert child.poll() is None and time.time() < deadline, "the run ended or took too long"
            time.sleep(0.1)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    checkpoint = latest_checkpoint(folder, "rl_model")
    k = checkpoint["num_timesteps"]
    assert checkpoint["replay_buffer"] is not None
    saved = load_from_pkl(checkpoint["replay_buffer"])  # both learners' buffers, as the checkpoint has them
    assert saved.env.size() == k and saved.feedback.size() > 0
    result = run([*args, "-n", "600", "--trained-agent", str(checkpoint["model"])], tmp_path)
    assert "Loading the checkpoint's replay buffer" in result.stdout
    resumed = tmp_path / "logs" / "cair" / "Pendulum-v1_2"
    model = CAIR.load(resumed / "Pendulum-v1.zip")
    assert model.num_timesteps == 600  # the step count went on from k, and stopped at the same total
    model.load_replay_buffer(resumed / "replay_buffer.pkl")
    assert model.replay_buffer.size() == 600
    np.testing.assert_array_equal(model.replay_buffer.observations[:k], saved.env.observations[:k])
    assert model.teach_buffer.size() > saved.feedback.size()


TRAINED = Path(__file__).resolve().parents[1] / "trained"


@pytest.mark.expensive
def test_the_shipped_walker_plays_and_records_right_after_install(tmp_path):
    # trained/ is laid out as rl-zoo3's rl-trained-agents: the zoo's enjoy and record_video find it with -f.
    result = run(["-m", "sb3_cair.enjoy", "--algo", "cair", "--env", "BipedalWalker-v3", "-f", str(TRAINED),
                  "--no-render", "-n", "200"], tmp_path)  # fmt: skip
    assert "BipedalWalker-v3_1" in result.stdout and "Loading" in result.stdout
    run(["-m", "sb3_cair.record_video", "--algo", "cair", "--env", "BipedalWalker-v3", "-f", str(TRAINED), "-n", "30",
         "-o", str(tmp_path / "videos")], tmp_path)  # fmt: skip
    assert list((tmp_path / "videos").glob("*.mp4"))
    model_file = TRAINED / "cair" / "BipedalWalker-v3_1" / "BipedalWalker-v3.zip"
    assert model_file.stat().st_size < 8_000_000  # small enough to ship in the repository
