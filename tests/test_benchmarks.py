"""The benchmark pipeline end to end on the smoke profile, and the quick start (both in subprocesses)."""

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def run(args, cwd=ROOT, timeout=600):
    result = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout, check=False
    )
    assert result.returncode == 0, f"{args} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result.stdout


@pytest.mark.expensive
def test_smoke_profile_runs_resumes_and_reports(tmp_path):
    out = run(["benchmarks/run.py", "smoke", "--results", str(tmp_path), "--progress-every", "2"])
    assert "finished: 2/2 cells done" in out
    cells = sorted(tmp_path.glob("smoke/*/*/seed_*/cell.json"))
    assert len(cells) == 2 and all(json.loads(c.read_text())["status"] == "done" for c in cells)
    codes = {json.loads(c.read_text())["code"] for c in cells}  # the commit each cell ran
    assert len(codes) == 1 and codes.pop() not in ("", "?")
    # Portable: no absolute path of this machine in what a cell records.
    for cell in cells:
        record = json.loads(cell.read_text())
        assert record["command"][0] == "python" and record["python"].count(".") == 2
        # what else the machine ran meanwhile, for wall-clock comparisons
        assert 0 < record["cpu_seconds"] <= record["wall_seconds"] * 1.5 and record["load_average"]["samples"] >= 1
        recorded = [cell] + list(cell.parent.glob("logs/*/*/*/*.yml")) + list(cell.parent.glob("logs/*/*/*/command.txt"))
        for path in recorded:
            assert str(ROOT) not in path.read_text() and sys.executable not in path.read_text(), path
    # A finished cell is never rerun; an unfinished one starts again from scratch.
    interrupted = cells[0]
    interrupted.write_text(json.dumps({"status": "running"}))
    (interrupted.parent / "leftover.txt").write_text("from the interrupted attempt")
    out = run(["benchmarks/run.py", "smoke", "--results", str(tmp_path)])
    assert "1 already done, 1 to run" in out and not (interrupted.parent / "leftover.txt").exists()
    assert json.loads(interrupted.read_text())["status"] == "done"
    report = run(["benchmarks/summarize.py", str(tmp_path / "smoke")])
    assert "steps to 50% success" in report and "| cair-push | 1 |" in report and "| sac | 1 |" in report
    assert "IQM over seeds" in report and "| cair-push | sac | " in report  # rliable's aggregate, P(CAIR > SAC)
    assert "torch" in report and "<cell>/logs" in report and "sb3-cair commits the cells ran" in report
    assert "success, mean of all evaluations" in report
    walls = [json.loads(c.read_text())["wall_seconds"] for c in cells]
    assert f"In all: 2 cells, {sum(walls) / 3600:.1f} CPU-hours" in report and "| rpm/cair-push | 1 | " in report
    for png in ("rpm_steps.png", "rpm_wallclock.png"):
        assert (tmp_path / "smoke" / png).stat().st_size > 1000
    only_sac = run(["benchmarks/summarize.py", str(tmp_path / "smoke"), "--rows", "rpm/sac", "--out", str(tmp_path / "s.md")])
    assert "| sac | 1 |" in only_sac and "| cair-push | 1 |" not in only_sac and (tmp_path / "rpm_steps.png").exists()
    per_seed = run(["benchmarks/per_seed.py", str(tmp_path / "smoke")])
    assert "| cair-push | 0 |" in per_seed and "| sac | 0 |" in per_seed and "at SAC's wall-clock" in per_seed
    assert re.search(r"\| \d+\.\d; \d+\.\d \|", per_seed)  # each cell's wall-clock, with the machine's load beside it
    # The diagnosis of the CAIR cell re-creates its teacher from the cell's config.
    cair_cell = tmp_path / "smoke" / "rpm" / "cair-push" / "seed_0"
    run(["benchmarks/diagnose.py", str(cair_cell), "--episodes", "1", "--out", str(tmp_path / "diag")])
    diagnosis = json.loads((tmp_path / "diag" / "diagnosis.json").read_text())
    assert diagnosis["teacher"] == ["sb3_cair.teachers.PushTeacher"]
    assert set(diagnosis["summary"]) == {"blend", "teach", "env"} and diagnosis["blend"]["steps"] == 100
    assert (tmp_path / "diag" / "diagnosis.png").stat().st_size > 1000
    # The trust measurement reads the CAIR cell only (SAC has no teacher to trust).
    run(["benchmarks/trust.py", str(tmp_path / "smoke"), "--steps", "30"])
    trust = json.loads((tmp_path / "smoke" / "trust.json").read_text())
    assert list(trust["rows"]) == ["rpm/cair-push"] and trust["cells"][0]["steps"] == 30
    assert 0.0 <= trust["rows"]["rpm/cair-push"]["trust_mean"] <= trust["cells"][0]["kappa"]


@pytest.mark.expensive
def test_quickstart(tmp_path):
    out = run(["-m", "sb3_cair.quickstart", "--env", "Pendulum-v1", "--steps", "400", "--eval-freq", "200",
               "--eval-episodes", "1", "--out", str(tmp_path / "qs")])  # fmt: skip
    import re

    assert re.search(r"^CAIR \(with its teacher\), [0-9.]+ min: episode return", out, re.M), out
    assert re.search(r"^SAC, [0-9.]+ min: episode return", out, re.M), out
    assert (tmp_path / "qs" / "learning_curve.png").stat().st_size > 1000
    for algo in ("cair", "sac"):
        assert (tmp_path / "qs" / algo / "Pendulum-v1_1" / "Pendulum-v1.zip").exists()
        assert (tmp_path / "qs" / algo / "Pendulum-v1_1" / "evaluations.npz").exists()


@pytest.mark.expensive
def test_teach_learning_and_distilled_oracle(tmp_path):
    tiny = ["learning_starts:200", "batch_size:32", "policy_kwargs:{net_arch: [16, 16]}"]
    run(["benchmarks/distill_oracle.py", "--rounds", "2", "--labels-per-round", "200", "--fit-steps", "20",
         "--episodes", "1", "--net-arch", "16", "16", "--out", str(tmp_path / "oracle.pt")])  # fmt: skip
    distilled = json.loads((tmp_path / "oracle.json").read_text())
    assert [r["labels"] for r in distilled["rounds"]] == [200, 400]
    assert distilled["scripted_expert"]["success_end"] == 1.0  # the expert solves every seeded episode
    for teacher in (["--teacher", "oracle", "--tolerance", "0.5"], ["--teacher", "oracle-net", "--oracle-net",
                    str(tmp_path / "oracle.pt")], ["--teacher", "push"]):  # fmt: skip
        run(["benchmarks/teach_learning.py", *teacher, "--steps", "500", "--eval-every", "250", "--episodes", "1",
             "--bound-steps", "10", "--results", str(tmp_path / "tl"), "--name", "tiny", "-p", *tiny])  # fmt: skip
    run(["benchmarks/teach_learning.py", "--teacher", "pg", "--mode", "cair", "--steps", "500", "--eval-every", "250",
         "--episodes", "1", "--results", str(tmp_path / "tl"), "--name", "tiny", "-p", *tiny])  # fmt: skip
    cair_mode = json.loads((tmp_path / "tl" / "pg" / "cair" / "tiny" / "seed_0.json").read_text())
    assert cair_mode["mode"] == "cair" and len(cair_mode["points"]) == 2
    results = {p.parts[-4]: json.loads(p.read_text()) for p in (tmp_path / "tl").glob("*/teach/tiny/seed_0.json")}
    assert set(results) == {"oracle-tol0.5", "oracle-net-tol0.2", "push"}
    for name, result in results.items():
        assert [p["step"] for p in result["points"]] == [250, 500]
        assert ("supervised" in result["points"][-1]) == name.startswith("oracle")
        # These teachers speak on every step; the callback runs before the step's transition is stored.
        assert result["points"][-1]["labels"] == 499


def test_diagnosis_counts_what_the_teacher_says_and_kappa_zero_blend_is_env():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import gymnasium as gym
    import numpy as np
    import torch as th
    from diagnose import deterministic_actor, diagnose

    from sb3_cair import CAIR
    from sb3_cair.teachers import PushTeacher

    env = PushTeacher(gym.make("RobotPushMulti-v0"))
    model = CAIR("MlpPolicy", env, kappa=0.0, policy_kwargs=dict(net_arch=[16, 16]), seed=0)
    result = diagnose(model, env, episodes=2, seed=5)
    # kappa = 0: the blend is Env's actor, step for step.
    for key in ("success_end", "return_mean", "approved_frac", "contact_frac", "ever_at_goal_frac"):
        assert result["blend"][key] == result["env"][key], key
    assert result["blend"]["trust"]["mean_per_dim"] == [0.0, 0.0]
    # The approval counted is what the teacher said, recounted here independently for Teach's actor.
    # Teach's critic against the feedback its actor earned, recomputed here with the step-by-step recursion.
    act, approved, steps = deterministic_actor(model, "teach"), 0, 0
    q_values, uppers, lowers, gamma = [], [], [], model.teach_gamma
    for episode in range(2):
        obs, _ = env.reset(seed=5 + episode)
        done, said = False, []
        while not done:
            if len(said) < 20:
                obs_t, _ = model.policy.obs_to_tensor(obs)
                with th.no_grad():
                    q_values.append(float(th.min(*model.teach_critic(obs_t, model.teach_actor(obs_t, deterministic=True)))))
            obs, _, terminated, truncated, info = env.step(act(obs))
            approved += info["feedback"] == 1
            said.append(info["feedback"])
            steps += 1
            done = terminated or truncated
        # the most a step can add to the soft value: Teach's entropy coefficient times 2 log 2 (two action dims)
        bonus = model.teach_ent_coef * 2 * np.log(2)
        upper, lower = (0.0, 0.0) if terminated else ((1 + bonus) / (1 - gamma), -1 / (1 - gamma))
        backwards = []
        for value in reversed(said):  # the bonus counts from the next step in the episode on (the tail has its own)
            upper, lower = value + gamma * (upper + (bonus if backwards else 0.0)), value + gamma * lower
            backwards.append((upper, lower))
        uppers += [u for u, _ in backwards[::-1][:20]]
        lowers += [v for _, v in backwards[::-1][:20]]
    assert result["teach"]["steps"] == steps == 200
    assert result["teach"]["approved_frac"] == approved / steps
    check = result["teach"]["teach_critic"]
    assert check["states"] == 40 and check["gamma"] == gamma
    assert check["q_mean"] == pytest.approx(np.mean(q_values), abs=1e-5)
    assert check["earned_upper_mean"] == pytest.approx(np.mean(uppers))
    assert check["earned_lower_mean"] == pytest.approx(np.mean(lowers))
    assert check["above_upper_frac"] == np.mean(np.array(q_values) > np.array(uppers))
    assert "teach_critic" not in result["blend"] and "teach_critic" not in result["env"]
    assert np.isclose(sum(result["blend"]["trust"]["histogram_per_dim"][0]), 200)
    # both learners' own estimates on the blend's states: two critics, Teach's entropy coefficient as set
    learners = result["blend"]["learners"]
    assert learners["teach_ent_coef"] == pytest.approx(model.teach_ent_coef) and learners["ent_coef"] == 1.0
    assert np.isfinite(learners["q_mean"]) and learners["q_mean"] != learners["teach_q_mean"]
    assert "learners" not in result["teach"]  # (the blend's trajectories only)


def test_earned_bounds_count_the_feedback_and_the_tail_beyond_a_truncated_episode():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from diagnose import earned_bounds

    # gamma 0.5, feedback +1 then -1: from step 0, 1 - 0.5 = 0.5; from step 1, -1
    assert earned_bounds([5.0, 0.0], [1.0, -1.0], 0.5, terminated=True) == [(5.0, 0.5, 0.5), (0.0, -1.0, -1.0)]
    # truncated: every step after the end counts as -1 (lower) or +1 (upper), 0.5**k / (1 - 0.5) from step k on
    assert earned_bounds([5.0, 0.0], [1.0, -1.0], 0.5, terminated=False) == [(5.0, 0.0, 1.0), (0.0, -2.0, 0.0)]
    # an entropy bonus of 0.25 a step raises the upper bound from the next step on, the tail's steps included
    assert earned_bounds([5.0, 0.0], [1.0, -1.0], 0.5, False, 0.25) == [(5.0, 0.0, 1.25), (0.0, -2.0, 0.25)]


def test_one_sac_run_reads_at_each_slower_pace_within_its_minutes():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from simulated_person import at_pace

    done = ((3000, -90.0), (5000, 110.0), (7000, 90.0), (9000, 120.0))  # walks as 3 in a row from 5,000 to 9,000
    evaluations = [{"steps": n, "minutes": n / 25 / 60, "return": r} for n, r in done]
    row = {"algo": "sac", "env_id": "BipedalWalker-v3", "pace": 25.0, "max_minutes": 6.0, "evaluations": evaluations,
           "minutes_to_bar": 6.0, "steps_to_bar": 9000}  # fmt: skip
    at_10 = at_pace(row, 10.0, 10.0)  # 10 minutes at 10 steps/s are 6,000 steps: the walk at 9,000 is after them
    assert (at_10["pace"], at_10["minutes_to_bar"], at_10["steps_to_bar"]) == (10.0, None, None)
    assert [e["minutes"] for e in at_10["evaluations"]] == [5.0, 5000 / 600]
    at_10_longer = at_pace(row, 10.0, 15.0)
    assert (at_10_longer["minutes_to_bar"], at_10_longer["steps_to_bar"]) == (15.0, 9000)
    with pytest.raises(ValueError, match="only SAC"):
        at_pace({**row, "algo": "cair"}, 10.0, 10.0)


def test_a_simulated_person_reaches_the_bar_only_as_three_evaluations_in_a_row():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from simulated_person import first_at_bar

    def of(successes: list[float]) -> list[dict]:
        return [{"steps": 5000 * (i + 1), "success": s} for i, s in enumerate(successes)]

    assert first_at_bar("RobotPushMultiReach-v0", of([0.1, 0.9, 0.1, 0.2])) is None  # one lucky evaluation
    assert first_at_bar("RobotPushMultiReach-v0", of([0.1, 0.9, 0.3, 0.3, 0.6]))["steps"] == 20_000  # 0.9, 0.3, 0.3


def test_diagnosis_acts_on_normalized_observations_when_given_a_normalizer():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import gymnasium as gym
    from diagnose import rollouts

    from sb3_cair import CAIR
    from sb3_cair.teachers import PushTeacher

    env = PushTeacher(gym.make("RobotPushMulti-v0"))
    model = CAIR("MlpPolicy", env, policy_kwargs=dict(net_arch=[16, 16]), seed=0)
    seen = []

    def act(obs):
        seen.append(obs)
        return env.action_space.sample() * 0

    rollouts(act, env, 1, 3, model=model, normalize=lambda o: o * 0 + 7)
    assert len(seen) == 100  # act gets the env's observation (the caller normalizes inside its actor) ...
    from diagnose import deterministic_actor

    calls = []
    actor = deterministic_actor(model, "teach", normalize=lambda o: calls.append(o) or o)
    actor(env.observation_space.sample())
    assert len(calls) == 1  # ... and an actor built with a normalizer applies it once per call


def test_diagnosis_and_trust_load_a_model_trained_with_her(tmp_path):
    """A CAIR model whose Env learner replays with HerReplayBuffer (cair_her.yml) needs an env to load: both tools
    give it theirs, and act on the Dict observations."""
    import gymnasium as gym
    from stable_baselines3 import HerReplayBuffer

    from sb3_cair import CAIR
    from sb3_cair.teachers import PushTeacher

    env = PushTeacher(gym.make("RobotPushMultiReachGoal-v0"))
    model = CAIR("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=150, buffer_size=1000,
                 policy_kwargs=dict(net_arch=[16, 16]), seed=0)  # fmt: skip
    model.learn(250)  # past the first episode's end (100 steps at most), which HER needs before it samples
    model.save(tmp_path / "her.zip")
    run(["benchmarks/diagnose.py", "--model", str(tmp_path / "her.zip"), "--env", "RobotPushMultiReachGoal-v0",
         "--teacher", "sb3_cair.teachers.PushTeacher", "--episodes", "1", "--out", str(tmp_path / "diag")])  # fmt: skip
    result = json.loads((tmp_path / "diag" / "diagnosis.json").read_text())
    assert set(result["summary"]) == {"blend", "teach", "env"} and result["blend"]["steps"] >= 1
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from trust import measure

    assert 0.0 <= measure(tmp_path / "her.zip", "RobotPushMultiReachGoal-v0", 20, 0)["trust_mean"] <= 0.9


def test_memory_benchmark_reports_growth_after_the_buffers_fill(tmp_path):
    out = tmp_path / "memory.json"
    run(["benchmarks/memory.py", "--steps", "900", "--every", "100", "--buffer-size", "300", "--teach-buffer-size",
         "100", "--out", str(out)])  # fmt: skip
    result = json.loads(out.read_text())
    assert result["both_full_at_step"] is not None and result["both_full_at_step"] <= 600
    assert len(result["samples"]) == 9 and all(s["rss"] > 0 for s in result["samples"])
    assert result["rss_at_end_mib"] > 0 and "growth_after_full_mib" in result


def test_profiles_name_known_rows_and_noise_reuses_the_quick_folder(tmp_path):
    out = run(["benchmarks/run.py", "noise", "--results", str(tmp_path), "--dry-run"])
    lines = out.strip().splitlines()
    assert len(lines) == 3 * 7  # 3 seeds x (the shipped row, SAC, five imperfect teachers)
    assert sum("NoisyFeedback" in line for line in lines) == 9 and sum("SparseFeedback" in line for line in lines) == 6
    for profile in ("smoke", "quick", "confirm", "long", "paper"):
        run(["benchmarks/run.py", profile, "--results", str(tmp_path), "--dry-run"])  # every row is known
    runner = _runner()
    for profile, spec in runner.profiles.PROFILES.items():  # every profile's cells can be made (rows and budgets)
        cells = runner.cell.make_cells(profile, tmp_path, None, None)
        assert len(cells) == len(spec["rows"]) * len(spec["seeds"]), profile
    cells = runner.cell.make_cells("noise", tmp_path, None, None)
    assert {c.folder.parts[len(tmp_path.parts)] for c in cells} == {"quick"}


def _zoo_value(value):
    """A hyperparameter as the zoo and CAIR read it: ``-params`` values and YAML strings such as "dict(...)" evaluated."""
    if isinstance(value, str):
        try:
            return eval(value, {"dict": dict})  # the project's own YAML and rows, as the zoo evaluates -params
        except (NameError, SyntaxError):
            return value
    return dict(value) if isinstance(value, dict) else value


def test_every_committed_cair_cell_on_a_shipped_entry_runs_today_as_it_ran():
    import yaml

    runner = _runner()
    checked = 0
    for (conf, env_id), pins in runner.rows.PINNED_BEFORE_ISSUE_49.items():
        entries = yaml.safe_load((ROOT / "hyperparams" / f"{conf}.yml").read_text())
        for key, row in runner.profiles.KNOWN_ROWS.items():
            if row.conf != conf or row.env_id != env_id or not row.algo.startswith("cair"):
                continue
            today = {k: _zoo_value(v) for k, v in entries[env_id].items()}
            today |= {p.split(":", 1)[0]: _zoo_value(p.split(":", 1)[1]) for p in row.params}
            for config in sorted(ROOT.glob(f"benchmarks/results/*/{key}/seed_*/logs/*/*/*/config.yml"))[:1]:
                ran = {k: _zoo_value(v) for k, v in yaml.load(config.read_text(), Loader=yaml.UnsafeLoader).items()}
                for pinned_key in pins:  # a key the cell did not set ran at CAIR's default, as the pin's 0.0 does
                    assert today.get(pinned_key, 0.0) == ran.get(pinned_key, 0.0), (key, config, pinned_key)
                checked += 1
    assert checked >= 25  # the shipped rows, the teacher variants', the hand-over rows and the ablation's, at least


def _runner():
    """The runner's package (``benchmarks/runner``), its rooms imported."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import runner
    from runner import cell, cli, local, profiles  # noqa: F401

    return runner


def _finished(cell, seconds):
    """Mark ``cell`` done as if it had run for ``seconds``."""
    cell.folder.mkdir(parents=True, exist_ok=True)
    record = {"status": "done", "wall_seconds": seconds, "budget": {"steps": cell.budget.steps}}
    (cell.folder / "cell.json").write_text(json.dumps(record))


def test_durations_are_read_as_people_write_them():
    runner = _runner()
    assert runner.cli.parse_duration("5400") == 5400 and runner.cli.parse_duration("90m") == 5400
    assert runner.cli.parse_duration("2h30m") == 9000 and runner.cli.parse_duration("1.5h") == 5400
    for bad in ("", "soon", "2d", "m", "-1h"):
        with pytest.raises(ValueError, match="a duration like"):
            runner.cli.parse_duration(bad)
    for bad in ("soon", "0"):
        result = subprocess.run([sys.executable, "benchmarks/run.py", "smoke", "--time-limit", bad], cwd=ROOT,
                                capture_output=True, text=True, check=False)  # fmt: skip
        assert result.returncode == 2 and "--time-limit" in result.stderr


def test_threads_reach_the_cells_command_and_its_openmp_and_too_many_are_refused(tmp_path, monkeypatch):
    runner = _runner()
    out = run(["benchmarks/run.py", "smoke", "--results", str(tmp_path), "--dry-run", "--threads", "2", "--jobs", "1"])
    assert all("--num-threads 2" in line for line in out.strip().splitlines())
    assert "--num-threads 1" in run(["benchmarks/run.py", "smoke", "--results", str(tmp_path), "--dry-run"])
    too_many = ["--threads", "2", "--jobs", str(os.cpu_count())]
    for bad, message in ((["--threads", "0"], "at least 1"), (too_many, "use --jobs")):
        result = subprocess.run([sys.executable, "benchmarks/run.py", "smoke", "--results", str(tmp_path), *bad],
                                cwd=ROOT, capture_output=True, text=True, check=False)  # fmt: skip
        assert result.returncode == 2 and message in result.stderr, result.stderr
    # the training's OpenMP and MKL follow the command's --num-threads (one without it)
    for args, expected in ((["--num-threads", "3"], "3 3"), ([], "1 1")):
        show = "import os; print(os.environ['OMP_NUM_THREADS'], os.environ['MKL_NUM_THREADS'])"
        process = runner.backend.launch(["-c", show, *args], tmp_path)
        assert process.wait() == 0 and (tmp_path / "train.log").read_text().strip() == expected
    # a local run's default --jobs is the cores over --threads
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    assert runner.local.LocalBackend(argparse.Namespace(jobs=None, threads=2)).jobs == 2
    assert runner.local.LocalBackend(argparse.Namespace(jobs=None, threads=8)).jobs == 1
    cell = runner.cell.make_cells("smoke", tmp_path, ["rpm/sac"], [0], threads=2)[0]
    assert cell.command()[cell.command().index("--num-threads") + 1] == "2"


def test_estimates_come_from_the_slowest_finished_cell_of_the_row_in_this_profile_first(tmp_path):
    runner = _runner()
    long_cells = runner.cell.make_cells("long", tmp_path, ["rpm/sac", "rpm/td3", "bw/sac"], [0, 1, 2])
    quick_cells = runner.cell.make_cells("quick", tmp_path, ["rpm/sac", "rpm/td3"], [0])
    by_label = {c.label: c for c in long_cells}
    assert all(runner.cell.estimate_seconds(c, tmp_path) is None for c in long_cells)  # nothing finished yet
    _finished(quick_cells[1], 600.0)  # rpm/td3, quick (20,000 steps): 0.03 s a step
    assert runner.cell.estimate_seconds(by_label["rpm/td3/seed_1"], tmp_path) == pytest.approx(0.03 * 100_000)
    elsewhere = tmp_path / "confirm" / "rpm" / "td3" / "seed_6"  # another profile's folder, the same 100,000 steps
    elsewhere.mkdir(parents=True)
    (elsewhere / "cell.json").write_text(json.dumps({"status": "done", "wall_seconds": 1500.0, "budget": {"steps": 100_000}}))
    # the same budget elsewhere wins over a shorter budget's cells, slower a step as they are
    assert runner.cell.estimate_seconds(by_label["rpm/td3/seed_1"], tmp_path) == pytest.approx(1500.0)
    _finished(by_label["rpm/td3/seed_0"], 2000.0)  # the same profile's cells win over another profile's
    _finished(by_label["rpm/sac/seed_0"], 2400.0)
    _finished(by_label["rpm/sac/seed_2"], 3000.0)
    assert runner.cell.estimate_seconds(by_label["rpm/td3/seed_1"], tmp_path) == pytest.approx(2000.0)
    assert runner.cell.estimate_seconds(by_label["rpm/sac/seed_1"], tmp_path) == pytest.approx(3000.0)  # the slowest
    assert runner.cell.estimate_seconds(by_label["bw/sac/seed_0"], tmp_path) is None  # another task's row of that name
    (by_label["bw/sac/seed_1"].folder).mkdir(parents=True)
    (by_label["bw/sac/seed_1"].folder / "cell.json").write_text('{"status": "done"}')  # no budget recorded
    assert runner.cell.estimate_seconds(by_label["bw/sac/seed_0"], tmp_path) is None


class _InstantBackend:
    """A backend whose cells finish at once, recording which it was given."""

    def __init__(self):
        self.submitted, self.active = [], []

    def has_room(self):
        return True

    def submit(self, cell):
        self.submitted.append(cell.label)
        self.active.append(cell)

    def collect(self, timeout):
        finished, self.active = [(c, True, 1.0) for c in self.active], []
        return finished

    def running(self):
        return list(self.active)

    def waiting(self):
        return []

    def progress(self):
        return []


def test_a_time_limit_starts_only_the_cells_that_fit_and_lists_the_others(tmp_path, capsys):
    runner = _runner()
    cells = runner.cell.make_cells("long", tmp_path, ["rpm/cair-push", "rpm/sac", "bw/td3"], [1])
    estimates = {"rpm/cair-push/seed_1": 4800.0, "rpm/sac/seed_1": 2400.0, "bw/td3/seed_1": None}
    backend = _InstantBackend()
    deadline = time.time() + 3600  # an hour: SAC fits, CAIR does not; TD3 has nothing to go by
    failed = runner.cli.run_profile(backend, cells, cells, 1e9, deadline, lambda c: estimates[c.label])
    out = capsys.readouterr().out
    assert failed == [] and backend.submitted == ["rpm/sac/seed_1", "bw/td3/seed_1"]
    assert "later  rpm/cair-push/seed_1: about 1h20m" in out and "start  rpm/sac/seed_1 (about 40m00s)" in out
    assert "left for a later sitting (would not finish in time): ['rpm/cair-push/seed_1']" in out
    backend = _InstantBackend()
    runner.cli.run_profile(backend, cells, cells, 1e9)  # no limit: every cell, in order
    assert backend.submitted == [c.label for c in cells]


def test_the_confirmation_seeds_run_only_in_their_own_profile(tmp_path):
    runner = _runner()
    reserved = runner.profiles.RESERVED_SEEDS
    assert sorted(reserved) == [6, 7, 8, 13, 14, 15]
    for name, spec in runner.profiles.PROFILES.items():  # no other profile lists them among its seeds
        assert not {s for s in spec["seeds"] if reserved.get(s, name) != name}, name
    with pytest.raises(SystemExit, match=r"seeds \[6, 8\] are reserved for the profile 'handover-confirm'"):
        runner.cell.make_cells("long-reach", tmp_path, ["rpmb/sac"], [0, 6, 8])
    with pytest.raises(SystemExit, match=r"seeds \[13\] are reserved for the profile 'env-learning-confirm'"):
        runner.cell.make_cells("env-learning", tmp_path, ["rpmb/sac-small"], [13])
    cells = runner.cell.make_cells("handover-confirm", tmp_path, None, None)
    assert {c.seed for c in cells} == {6, 7, 8} and len(cells) == 3 * 10
    chosen = {c.row.task: c for c in cells if c.row.name in ("cair-push-tgamma09-envbc", "cair-seeable-envbc")}
    assert {task: c.budget.steps for task, c in chosen.items()} == {"rpmb": 100_000, "bw": 200_000}  # per task
    assert all(c.budget.checkpoint_every for c in cells)  # every cell goes on across sittings
    cells = runner.cell.make_cells("env-learning-confirm", tmp_path, ["rpmb/sac-small", "bw/sac"], None)
    assert sorted((c.label, c.budget.steps) for c in cells) == [
        *((f"bw/sac/seed_{s}", 200_000) for s in (13, 14, 15)),
        *((f"rpmb/sac-small/seed_{s}", 100_000) for s in (13, 14, 15)),
    ]
    assert all(c.budget.checkpoint_every for c in cells)


def test_progress_counts_a_resumed_cells_speed_from_the_step_it_resumed_at(tmp_path):
    runner = _runner()
    (cell,) = runner.cell.make_cells("long", tmp_path, ["rpm/cair-push"], [0])
    # 62,000 of 100,000 steps after 200 s, resumed at 60,000: 10 steps/s, so 3,800 s left (not 38,000 / 310 a second)
    report = runner.cli.progress([(cell, 62_000, 200.0)], 0, 0, 0, 1, time.time(), {cell.label: 60_000})
    assert "~1h03m left" in report
    fresh = runner.cli.progress([(cell, 2_000, 200.0)], 0, 0, 0, 1, time.time())
    assert "~2h43m left" in fresh  # 98,000 steps at 10 a second
    just_resumed = runner.cli.progress([(cell, 60_000, 5.0)], 0, 0, 0, 1, time.time(), {cell.label: 60_000})
    assert "~? left" in just_resumed  # no step made yet in this sitting: nothing to go by


class _SlowFinishingBackend(_InstantBackend):
    """One cell at a time, each recorded as finished after two hours of wall-clock."""

    def has_room(self):
        return not self.active

    def collect(self, timeout):
        for cell in self.active:
            _finished(cell, 7200.0)
        return super().collect(timeout)


def test_a_time_limit_judges_each_cell_by_the_cells_finished_so_far_in_the_same_sitting(tmp_path, capsys):
    runner = _runner()
    cells = runner.cell.make_cells("long", tmp_path, ["rpm/sac"], [0, 1, 2])
    _finished(cells[0], 1800.0)  # seed 0 from an earlier sitting: half an hour
    backend = _SlowFinishingBackend()
    deadline = time.time() + 3600  # seed 1 fits by seed 0; seed 1 then takes two hours, so seed 2 does not
    runner.cli.run_profile(backend, cells, cells[1:], 1e9, deadline, lambda c: runner.cell.estimate_seconds(c, tmp_path))
    out = capsys.readouterr().out
    assert backend.submitted == ["rpm/sac/seed_1"] and "start  rpm/sac/seed_1 (about 30m00s)" in out
    assert "later  rpm/sac/seed_2: about 2h00m" in out


def test_the_load_meter_reads_a_cells_cpu_seconds_and_the_machines_load():
    runner = _runner()
    from runner.backend import LoadMeter

    burn = "import time\nwhile time.process_time() < 0.6: pass"  # 0.6 s of CPU, however loaded the machine is
    process = subprocess.Popen([sys.executable, "-c", burn])
    meter = LoadMeter(process.pid)
    while True:
        meter.sample()
        if process.poll() is not None:
            break
        time.sleep(0.05)
    summary = meter.summary()
    assert runner is not None and process.returncode == 0
    # the interpreter's start-up adds a little; the last reading is the exited process's own
    assert 0.6 <= summary["cpu_seconds"] < 2.0
    assert summary["load_average"]["samples"] == len(meter.loads) >= 2
    assert 0 <= summary["load_average"]["mean"] <= summary["load_average"]["max"]
    assert summary["cores"] == os.cpu_count()
    assert isinstance(summary["cpu"], str) and summary["cpu"]  # the processor, for wall-clock comparisons
    meter.sample()  # reaped: nothing to read, the last reading stays
    assert meter.summary()["cpu_seconds"] == summary["cpu_seconds"]


def test_a_resumed_cell_is_estimated_by_the_steps_it_has_left(tmp_path):
    runner = _runner()
    done, resumed = runner.cell.make_cells("long", tmp_path, ["rpm/sac"], [0, 1])
    _finished(done, 1800.0)  # 100,000 steps in half an hour
    assert runner.cell.estimate_seconds(resumed, tmp_path) == pytest.approx(1800.0)
    # an unfinished attempt that left a checkpoint at 60,000 steps
    run_folder = resumed.folder / "logs" / "sac" / "RobotPushMulti-v0_1"
    run_folder.mkdir(parents=True)
    (run_folder / "rl_model_60000_steps.zip").write_bytes(b"")
    (run_folder / "rl_model_latest.json").write_text(json.dumps({"model": "rl_model_60000_steps.zip", "num_timesteps": 60000}))
    (resumed.folder / "cell.json").write_text(json.dumps({"status": "started"}))
    assert resumed.resume_point()[1] == 60_000
    assert runner.cell.estimate_seconds(resumed, tmp_path) == pytest.approx(720.0)


def test_a_curves_bootstrap_is_rliables_mean_at_each_point_and_the_same_when_regenerated():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import summarize
    from rliable import metrics

    def per_point(scores):  # rliable's aggregate mean, one point at a time (what the curve vectorizes)
        return np.array([metrics.aggregate_mean(scores[..., t]) for t in range(scores.shape[-1])])

    matrix = np.random.default_rng(3).random((3, 7))
    mean, interval = summarize.bootstrap_curve(matrix, reps=300)
    expected = summarize.seeded_estimates({"x": matrix[:, None, :]}, per_point, 300)
    np.testing.assert_array_equal(mean, expected[0]["x"])
    np.testing.assert_array_equal(interval, expected[1]["x"])
    assert (interval[0] < mean).all() and (mean < interval[1]).all()
    np.testing.assert_array_equal(summarize.bootstrap_curve(matrix, reps=300)[1], interval)  # seeded


def test_the_bipedalwalker_table_sets_the_early_evaluations_beside_the_late_ones():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import summarize

    steps = np.arange(1, 21) * 5000  # the long profile's evaluations

    def run(row, seed, values):
        values = np.asarray(values, dtype=float)
        return summarize.Run("bw", row, seed, steps, values, values, steps / 50.0, 2000.0, ["python"], "c", "t", 100_000)

    leads_early = [100.0] * 9 + [0.0] * 11  # evaluations before 50,000: 9 of them
    rows = {"cair-seeable": [run("cair-seeable", 0, leads_early)], "sac": [run("sac", 0, [0.0] * 9 + [200.0] * 11)]}
    header, _, cair, sac = summarize.table_bw(rows)
    assert "return, mean of the evaluations before 50,000" in header and "from 50,000" in header
    assert cair.endswith("| 100.00 | 0.00 |") and sac.endswith("| 0.00 | 200.00 |")


def test_the_report_says_where_its_cells_ran_not_where_it_was_made():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import summarize

    steps = np.array([5000, 10000])

    def run(seed, processors, threads, wall=3600.0):
        values = np.zeros(2)
        return summarize.Run("rpm", "sac", seed, steps, values, values, steps / 50.0, wall, ["python"], "c", "t",
                             10_000, threads=threads, processors=processors)  # fmt: skip

    runs = [run(0, ("Xeon",), 1), run(1, ("Xeon", "EPYC"), 2), run(2, (), 1)]
    where, threads = summarize.environment(runs)[1:3]
    assert "Xeon: 1 cell; Xeon then EPYC: 1 cell; not recorded (before cell.json kept it): 1 cell" in where
    assert "`--num-threads 1`: 2 cells; `--num-threads 2`: 1 cell" in threads
    # A cell's CPU-hours count the cores its threads asked for: 1 + 2 + 1 hours of wall-clock at 1, 2 and 1 threads.
    assert "| rpm/sac | 3 | 60.0 (60.0-60.0) | 3 | 4.00 |" in summarize.cost_lines(runs)
    assert any(line.startswith("In all: 3 cells, 4.0 CPU-hours") for line in summarize.cost_lines(runs))


@pytest.mark.expensive
def test_a_killed_cell_resumes_and_makes_the_evaluations_of_one_that_ran_through(tmp_path):
    # The long profiles' way (checkpoints as restart points, sb3_cair.train --exact-resume), on reading B, where
    # episodes end early and a checkpoint can fall inside one.
    import signal
    import time

    import torch as th

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import summarize
    from runner import cell as runner_cell
    from runner import local, profiles

    from sb3_cair import CAIR

    def row(name):  # the same settings under two names, for the report to tell them apart
        return profiles.Row("rpmb", name, "cair", "RobotPushMultiReach-v0", "cair")

    budget = profiles.Budget(800, 200, 2, checkpoint_every=200)
    params = ["learning_starts:100", "batch_size:64", "policy_kwargs:dict(net_arch=[64, 64])"]
    straight = runner_cell.Cell(row("straight"), 4, budget, params, tmp_path / "p" / "rpmb" / "straight" / "seed_4")
    process = local.start(straight)
    process.wait()
    assert local.finish(straight, process), (straight.folder / "train.log").read_text()[-3000:]

    killed = runner_cell.Cell(row("killed"), 4, budget, params, tmp_path / "p" / "rpmb" / "killed" / "seed_4")
    process = local.start(killed)
    deadline = time.time() + 300
    while (point := killed.resume_point()) is None or point[1] < 400:
        assert process.poll() is None and time.time() < deadline, (killed.folder / "train.log").read_text()[-3000:]
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert not killed.is_done() and killed.resume_point() is not None
    steps_before = runner_cell.steps_done(killed.folder)
    process = local.start(killed)  # as the runner's next sitting does
    assert json.loads((killed.folder / "cell.json").read_text())["resumed_from_steps"] >= 400
    process.wait()
    assert local.finish(killed, process), (killed.folder / "train.log").read_text()[-3000:]
    assert steps_before >= 400 and runner_cell.steps_done(killed.folder) == 800

    def last_run(cell):
        return runner_cell.run_folders(cell.folder)[-1]

    assert len(runner_cell.run_folders(killed.folder)) == 2 and len(runner_cell.run_folders(straight.folder)) == 1
    with np.load(last_run(straight) / "evaluations.npz") as a, np.load(last_run(killed) / "evaluations.npz") as b:
        assert sorted(a) == sorted(b) and list(a["timesteps"]) == [200, 400, 600, 800]
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    final = [CAIR.load(last_run(cell) / "RobotPushMultiReach-v0.zip", device="cpu") for cell in (straight, killed)]
    for part, tensors in final[0].get_parameters().items():
        for name, value in tensors.items():
            if isinstance(value, th.Tensor):
                assert th.equal(value, final[1].get_parameters()[part][name]), f"{part}.{name}"
    record = json.loads((killed.folder / "cell.json").read_text())
    assert record["status"] == "done" and [s["until"] for s in record["sittings"]] == ["killed", "done"]
    # each sitting's processor: the killed one's from the running marker, the last one's with its load
    assert [s["cpu"] for s in record["sittings"]] == [runner_cell.processor()] * 2 == [record["cpu"]] * 2
    assert not list(killed.folder.glob("logs/*/*/rl_model_*")) and not list(killed.folder.glob("logs/*/*/*.pkl"))
    # the report joins the sittings: one run, its wall-clock increasing through the resume
    runs = {r.row: r for r in summarize.load_runs(tmp_path / "p")}
    assert list(runs["killed"].steps) == [200, 400, 600, 800] and np.all(np.diff(runs["killed"].wall) > 0)
    assert runs["killed"].cost_total >= runs["killed"].wall_total
    assert "ever_at_goal" in runs["killed"].ball
    np.testing.assert_array_equal(runs["killed"].values, runs["straight"].values)


def test_tamer_diagnose_scores_h_on_each_cells_own_states(tmp_path):
    """tamer_diagnose.py on a reading-B cell: H's agreement with the expert on the expert's states and on the states
    the cell's own final model visits, each beside the majority-class share of its states."""
    import gymnasium as gym

    from sb3_cair import DQNTAMER
    from sb3_cair.teachers import DiscreteOracleTeacher

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from tamer_diagnose import own_states

    env = DiscreteOracleTeacher(gym.make("RobotPushMultiReachDiscrete-v0"))
    model = DQNTAMER("MlpPolicy", env, learning_starts=50, policy_kwargs=dict(net_arch=[16]), seed=0)
    model.learn(200)
    run_folder = tmp_path / "rpmb" / "dqn-tamer-options" / "seed_4" / "logs" / "dqn_tamer" / "RobotPushMultiReachDiscrete-v0_1"
    run_folder.mkdir(parents=True)
    model.save(run_folder / "RobotPushMultiReachDiscrete-v0.zip")
    out = tmp_path / "diagnose.json"
    run(["benchmarks/tamer_diagnose.py", str(tmp_path), "--task", "rpmb", "--episodes", "2", "--out", str(out)])
    result = json.loads(out.read_text())
    cell = result["rows"]["dqn-tamer-options/seed_4"]
    assert "--task rpmb" in result["command"] and cell["own_states"]["states"] >= 2
    assert 2 <= cell["own_states"]["states"] <= 200 and 2 <= result["states"] <= 200  # two episodes of at most 100
    for scores in (cell, cell["own_states"]):
        assert 0.0 <= scores["h_argmax_is_expert"] <= 1.0 and 0.0 < scores["majority_class_share"] <= 1.0
    # The own states are the saved model's rollouts from the same seeded resets: recomputed here, the same ones.
    states, actions = own_states(
        DQNTAMER.load(run_folder / "RobotPushMultiReachDiscrete-v0.zip"), "RobotPushMultiReachDiscrete-v0", 2, 1000
    )
    assert len(states) == cell["own_states"]["states"]
    assert cell["own_states"]["majority_class_share"] == pytest.approx(np.bincount(actions).max() / len(actions))


def test_the_teaching_pages_no_teacher_reference_equals_its_regeneration_from_the_cells():
    assert "matches the cells" in run(["benchmarks/no_teacher_reference.py", "--check"])


def test_the_wall_clock_of_an_evaluation_after_the_last_logged_episode_is_the_cells_whole():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from types import SimpleNamespace

    from runs import wall_at

    run = SimpleNamespace(wall=np.array([60.0, np.nan]), wall_total=900.0)  # the budget's evaluation: no episode end
    assert (wall_at(run, 0), wall_at(run, 1)) == (60.0, 900.0)


def test_the_aggregate_intervals_are_the_same_on_regeneration_and_whichever_rows_sit_beside():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import summarize

    steps = np.array([5000, 10000])

    def runs(row, values):
        return [summarize.Run("rpmb", row, seed, steps, np.full(2, v), np.full(2, v), steps / 50.0, 60.0, ["python"],
                              "c", "t", 10_000) for seed, v in enumerate(values)]  # fmt: skip

    rows = {"cair-push": runs("cair-push", [0.7, 0.3, 0.6]), "sac": runs("sac", [0.2, 0.25, 0.1])}
    first = summarize.aggregate_lines("rpmb", rows, reps=500)
    assert first == summarize.aggregate_lines("rpmb", rows, reps=500)
    wider = summarize.aggregate_lines("rpmb", {**rows, "td3": runs("td3", [0.05, 0.3, 0.2])}, reps=500)
    kept = [line for line in first if line.startswith(("| cair-push |", "| sac |"))]
    assert len(kept) == 3 and all(line in wider for line in kept)
