"""Env learning from the blend's data: LayerNorm critics, Teach's proposal in Env's target (IBRL), Env acting alone on
a share of the episodes (JSRL), and the evaluations of each learner alone. Each option is off by default."""

import csv

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv
from torch import nn

from sb3_cair import CAIR
from sb3_cair.cair.env_learning import EnvEpisodes, TeachProposalTarget
from sb3_cair.common.critics import LayerNormContinuousCritic
from sb3_cair.common.evaluation import InfoEvalCallback
from sb3_cair.experimental import HandoverCAIR
from tests.conftest import SMALL, taught_pendulum

SMALL_LN = dict(net_arch=[64, 64], critic_layer_norm=True)


def small_cair(**kwargs):
    options = dict(learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0)
    options.update(kwargs)
    return CAIR("MlpPolicy", taught_pendulum(), **options)


def test_defaults_are_the_papers():
    model = small_cair()
    assert model.env_episode_share == 0.0 and model._env_episodes is None
    assert not model.policy.critic_layer_norm
    assert not any(isinstance(m, nn.LayerNorm) for m in model.policy.modules())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(env_episode_share=1.5), "env_episode_share"),
        (dict(env_episode_share=-0.1), "env_episode_share"),
        (dict(env_episode_share="half"), "env_episode_share"),
        (dict(env_episode_share=True), "env_episode_share"),
        (dict(policy_kwargs=dict(net_arch=[8], critic_layer_norm="on")), "critic_layer_norm"),
    ],
)
def test_bad_option_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small_cair(**kwargs)


def test_layer_norm_critic_is_bounded_for_any_action_and_survives_save_and_load(tmp_path):
    model = small_cair(policy_kwargs=SMALL_LN)
    for critic in (model.critic, model.critic_target, model.teach_critic, model.teach_critic_target):
        assert isinstance(critic, LayerNormContinuousCritic)
        assert sum(isinstance(m, nn.LayerNorm) for m in critic.modules()) == 4  # two hidden layers, twin critics
    # LayerNorm's output has norm sqrt(width) (times its gain): the value of any input, however far from the data,
    # is bounded by |w_out| sqrt(width) max|gain| + |b_out| plus the shift of the last LayerNorm's bias
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(16)]))
    far = th.full((16, 1), 1e6)
    for q_net in model.critic.q_networks:
        out, norm = q_net[-1], q_net[-3]
        bound = (out.weight.norm() * (norm.weight.abs().max() * 64**0.5 + norm.bias.norm()) + out.bias.abs()).item()
        value = q_net(th.cat([obs, far], dim=1))
        assert value.abs().max().item() <= bound + 1e-4
    model.learn(150)
    model.save(tmp_path / "m")
    loaded = CAIR.load(tmp_path / "m")
    assert loaded.policy.critic_layer_norm and isinstance(loaded.critic, LayerNormContinuousCritic)
    for name, param in model.policy.state_dict().items():
        assert th.equal(param, loaded.policy.state_dict()[name]), name


def test_teach_proposal_target_is_the_better_of_both_actions_and_keeps_the_target_parameters():
    model = small_cair()
    target = TeachProposalTarget(model.critic_target, model.teach_actor)
    assert [p.data_ptr() for p in target.parameters()] == [p.data_ptr() for p in model.critic_target.parameters()]
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(32)]))
    env_action = th.rand(32, 1) * 2 - 1
    twins = target(obs, env_action)
    assert len(twins) == 2 and th.equal(twins[0], twins[1])
    # an independent computation: the lower twin of each action, then the higher of the two actions
    with th.no_grad():
        teach_action = model.teach_actor(obs, deterministic=True)
        q_env = th.minimum(*model.critic_target(obs, env_action))
        q_teach = th.minimum(*model.critic_target(obs, teach_action))
    assert th.allclose(twins[0], th.maximum(q_env, q_teach))
    assert target.last_teach_share == pytest.approx(float((q_teach > q_env).float().mean()))


def test_teach_proposal_target_is_handover_cairs_changes_only_envs_learning_and_is_logged(tmp_path):
    for bad in ("yes", 1):
        with pytest.raises(ValueError, match="teach_proposal_target"):
            HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, teach_proposal_target=bad)
    with pytest.raises(TypeError, match="teach_proposal_target"):  # it lost: not CAIR's
        small_cair(teach_proposal_target=True)
    default = small_cair().learn(300)
    on = HandoverCAIR("MlpPolicy", taught_pendulum(), learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0,
                      teach_proposal_target=True).learn(300)  # fmt: skip
    assert "train/teach_proposal_share" in on.logger.name_to_value
    assert 0.0 <= on.logger.name_to_value["train/teach_proposal_share"] <= 1.0
    assert not th.equal(on.critic.qf0[0].weight, default.critic.qf0[0].weight)
    assert type(on.critic_target).__name__ == "ContinuousCritic"  # the wrapper is gone after the update
    on.save(tmp_path / "m")
    assert HandoverCAIR.load(tmp_path / "m").teach_proposal_target is True
    with pytest.warns(UserWarning, match="teach_proposal_target"):  # CAIR loads it without the option, and says so
        CAIR.load(tmp_path / "m")


def test_env_episodes_draw_the_share_from_their_own_generator():
    episodes = EnvEpisodes(0.25, n_envs=2, seed=3)
    for _ in range(2000):
        episodes.episodes_ended(np.array([True, False]))
    assert episodes.episodes == 2000 and abs(episodes.env_episodes / 2002 - 0.25) < 0.03
    again = EnvEpisodes(0.25, n_envs=2, seed=3)
    for _ in range(2000):
        again.episodes_ended(np.array([True, False]))
    assert again.env_episodes == episodes.env_episodes


def test_env_acts_alone_in_its_episodes_and_the_blend_elsewhere():
    model = small_cair(kappa=1.0)
    model.learn(200)
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(8)]))
    policy = model.policy
    with th.no_grad():
        env_only = policy.actor(obs, deterministic=True)
        blend = policy._predict(obs, deterministic=True)
        policy.env_acts = th.tensor([[True], [False]] * 4)
        masked = policy._predict(obs, deterministic=True)
        policy.env_acts = None
    assert th.equal(masked[0::2], env_only[0::2]) and th.equal(masked[1::2], blend[1::2])
    assert not th.allclose(blend, env_only)  # (so that the check above could fail)


def test_env_episode_share_acts_env_alone_in_training_and_is_logged(tmp_path):
    model = small_cair(env_episode_share=0.5, kappa=1.0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    seen = []
    original = model.policy.blended_distribution

    def spy(observation):
        seen.append(None if model.policy.env_acts is None else bool(model.policy.env_acts.all()))
        return original(observation)

    model.policy.blended_distribution = spy  # type: ignore[method-assign]
    model.learn(1200, log_interval=1)  # six Pendulum episodes of 200 steps
    episodes = model._env_episodes
    assert episodes.episodes == 6
    assert set(seen) == {True, False} and model.policy.env_acts is None
    with open(tmp_path / "progress.csv") as f:
        last = list(csv.DictReader(f))[-1]
    assert float(last["rollout/env_episodes"]) == pytest.approx(episodes.env_episodes / episodes.episodes)


def evaluated(tmp_path, **kwargs):
    model = small_cair(**kwargs)
    callback = InfoEvalCallback(DummyVecEnv([taught_pendulum]), n_eval_episodes=2, eval_freq=150, log_path=str(tmp_path))
    model.learn(300, callback=callback)
    return np.load(tmp_path / "evaluations.npz")


def test_each_evaluation_reads_the_blend_env_alone_and_teach_alone_on_the_same_episodes(tmp_path):
    data = evaluated(tmp_path / "blend")
    for key in ("env_results", "teach_results"):
        assert data[key].shape == data["results"].shape == (2, 2)
    assert not np.array_equal(data["env_results"], data["teach_results"])
    # with no trust the blend is Env's actor: its evaluation is Env's alone, episode for episode (same resets)
    no_trust = evaluated(tmp_path / "kappa0", kappa=0.0)
    np.testing.assert_array_equal(no_trust["results"], no_trust["env_results"])


def _report_module():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import env_learning
    import runs

    return env_learning, runs


def _run(runs, row, q, ent, alone=None, task="rpmb"):
    steps = np.arange(1, len(q) + 1) * 2500
    values = np.full(len(q), 0.3)
    return runs.Run(task, row, 0, steps, values, values, steps / 40.0, 100.0, ["python"], "x", "now", int(steps[-1]),
                    readings={"q_mean": np.asarray(q, float), "ent_coef": np.asarray(ent, float)},
                    alone=alone or {})  # fmt: skip


def test_the_report_flags_a_critic_out_of_its_range_and_a_runaway_entropy_coefficient():
    report, runs = _report_module()
    sac = _run(runs, "sac-small", [-3, -20, -40, -60], [0.2, 0.02, 0.02, 0.02])
    fine = _run(runs, "cair", [-3, -25, -50, -80], [0.2, 0.03, 0.03, 0.04])
    diverged = _run(runs, "cair", [-3, -25, 40, 900], [0.2, 0.03, 0.5, 3.0])
    assert report.flags("rpmb", fine, sac) == []
    found = report.flags("rpmb", diverged, sac)
    assert len(found) == 2 and "Env critic -25 to +900" in found[0] and "150x SAC's" in found[1]
    # BipedalWalker-v3 has no bound from its rewards: three times SAC's range on the same seed
    walker_sac = _run(runs, "sac", [-10, 5, 20, 30], [0.2, 0.1, 0.1, 0.1], task="bw")
    assert report.flags("bw", _run(runs, "cair", [-10, 20, 60, 80], [0.2, 0.1, 0.1, 0.1], task="bw"), walker_sac) == []
    assert report.flags("bw", _run(runs, "cair", [-10, 20, 60, 95], [0.2, 0.1, 0.1, 0.1], task="bw"), walker_sac)
    # SAC's own critic is read against the rewards' bound too (the table's last column)
    low_sac = _run(runs, "sac-small", [-3, -60, -118, -90], [0.2, 0.02, 0.02, 0.02])
    table = report.critic_table("rpmb", {"sac-small": [low_sac], "cair": [fine]}, "sac-small")
    assert table[2].endswith("| critic -118 to -3 |") and table[3].endswith("| none |")
    assert report.critic_table("rpmb", {"sac-small": [sac]}, "sac-small")[2].endswith("| none |")


def test_the_report_names_each_baseline_by_what_it_trains():
    report, runs = _report_module()

    def baseline(row, algo, conf):
        run = _run(runs, row, [-3, -20, -40], [0.2, 0.02, 0.02])
        env = "RobotPushMultiReachGoal-v0" if row.endswith("goal") else "RobotPushMultiReach-v0"
        run.command = ["python", "-m", "sb3_cair.train", "--algo", algo, "--env", env, "-conf", conf]
        return run

    rows = {"sac": [baseline("sac", "sac", "sac")], "td3": [baseline("td3", "td3", "td3")],
            "sac-her": [baseline("sac-her", "sac", "sac_her")],
            "sac-her-goal": [baseline("sac-her-goal", "sac", "sac")]}  # fmt: skip
    shown = {line.split(" | ")[0].strip("| "): line.split(" | ")[2] for line in report.row_table("rpmb", rows, "sac")[2:]}
    assert shown == {"sac": "SAC", "td3": "TD3", "sac-her": "SAC+HER", "sac-her-goal": "SAC+HER"}


def test_the_report_reads_the_random_floor_on_its_own_seeds_resets(tmp_path, monkeypatch):
    import json

    report, runs = _report_module()
    floors = {"final, reading B": {"success_rate": 0.13, "episodes": 300},
              "final, reading B, seeds 13 14 15": {"success_rate": 0.1, "episodes": 300}}  # fmt: skip
    (tmp_path / "random_floor.json").write_text(json.dumps({"floors": floors}))
    monkeypatch.setattr(runs, "FLOOR", tmp_path / "random_floor.json")

    def rows(*seeds):
        found = [_run(runs, "sac", [-3, -20], [0.2, 0.02]) for _ in seeds]
        for run, seed in zip(found, seeds, strict=True):
            run.seed = seed
        return {"sac": found}

    assert report.floor_line("rpmb", rows(0, 1, 2), "final")[1].endswith("(seeds 0, 1, 2): 0.130 over 300 episodes.")
    assert report.floor_line("rpmb", rows(13, 14, 15), "final")[1].endswith("(seeds 13, 14, 15): 0.100 over 300 episodes.")
    missing = report.floor_line("rpmb", rows(6, 7), "final")[1]
    assert "not measured" in missing and "--seeds 6 7" in missing
    assert report.floor_line("bw", rows(13), "final") == []


def test_a_level_of_three_evaluations_is_not_met_by_one_lucky_evaluation():
    _, runs = _report_module()
    run = _run(runs, "cair", [-1] * 6, [0.1] * 6)
    run.values = np.array([0.1, 0.6, 0.1, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(runs.level(run.values), [0.8 / 3, 1.1 / 3, 1.0 / 3, 0.5])
    assert runs.first_level(run, 0.5) == int(run.steps[5]) and runs.first_level(run, 0.6) is None


def test_a_resumed_run_fills_the_evaluations_made_before_an_array_was_kept_with_nan(tmp_path):
    first = evaluated(tmp_path / "first")  # two evaluations, at 150 and 300 steps
    older = tmp_path / "older.npz"  # as a file written before the per-learner arrays, readings and trust were kept
    np.savez(older, **{k: first[k] for k in ("timesteps", "results", "ep_lengths")})
    model = small_cair()
    model.learn(150)
    callback = InfoEvalCallback(DummyVecEnv([taught_pendulum]), n_eval_episodes=2, eval_freq=150,
                                log_path=str(tmp_path / "resumed"))  # fmt: skip
    callback.init_callback(model)
    assert callback.resume(older, 150) == 1
    model.learn(150, callback=callback, reset_num_timesteps=False)
    data = np.load(tmp_path / "resumed" / "evaluations.npz")
    assert list(data["timesteps"]) == [150, 300]
    for key in ("env_results", "teach_results", "trust_mean"):  # per episode: a row of NaN, then the evaluation's
        assert data[key].shape == (2, 2) and np.isnan(data[key][0]).all() and np.isfinite(data[key][1]).all(), key
    for key in ("q_mean", "ent_coef", "teach_q_mean"):  # one value per evaluation
        assert data[key].shape == (2,) and np.isnan(data[key][0]) and np.isfinite(data[key][1]), key


def test_the_outcome_hand_over_moves_one_stage_a_block_by_the_episodes_evidence_only():
    from sb3_cair.cair.trust_factors import OutcomeHandover

    def block(handover, env_returns, blend_returns):
        # one environment; each episode ends in the step that brings its return
        for value, by_env in [(r, False) for r in blend_returns] + [(r, True) for r in env_returns]:
            scale = handover.update(np.array([value]), np.array([True]), np.array([by_env]))
        return scale

    handover = OutcomeHandover(window=4, n_envs=1)
    assert handover.scale == 1.0
    better, worse = [-10.0, -12.0, -11.0, -9.0], [-50.0, -60.0, -55.0, -45.0]
    assert block(handover, better, worse) == 0.5 and handover.blocks == 1 and handover.last_z > 1.645
    assert block(handover, [-30.0, -40.0, -20.0, -35.0], [-25.0, -45.0, -30.0, -32.0]) == 0.5  # no evidence: kept
    assert block(handover, better, worse) == 0.25
    assert block(handover, better, worse) == 0.0
    assert block(handover, better, worse) == 0.0  # the ladder's end
    assert block(handover, worse, better) == 0.25  # the blend's episodes better: one stage back
    # a block waits for its window of Env's episodes; the blend's alone never close it
    waiting = OutcomeHandover(window=4, n_envs=1)
    assert block(waiting, better[:3], worse * 10) == 1.0 and waiting.blocks == 0
    # returns are summed per environment over the steps of each episode
    two = OutcomeHandover(window=2, n_envs=2)
    for _ in range(3):
        two.update(np.array([-1.0, -2.0]), np.array([False, False]), np.array([True, False]))
    two.update(np.array([-1.0, -2.0]), np.array([True, True]), np.array([True, False]))
    assert two.env_returns == [-4.0] and two.blend_returns == [-8.0]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(outcome_window=1, env_episode_share=0.25), "at least 2"),
        (dict(outcome_window=2.5, env_episode_share=0.25), "whole number"),
        (dict(outcome_window=True, env_episode_share=0.25), "whole number"),
        (dict(outcome_window=10), "env_episode_share > 0"),
        (dict(outcome_window=10, env_episode_share=0.0), "env_episode_share > 0"),
    ],
)
def test_bad_outcome_windows(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HandoverCAIR("MlpPolicy", taught_pendulum(), policy_kwargs=SMALL, **kwargs)


def test_the_outcome_hand_over_runs_in_training_scales_the_blend_and_is_saved(tmp_path):
    model = HandoverCAIR("MlpPolicy", taught_pendulum(), learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0,
                         env_episode_share=0.5, outcome_window=2, kappa=1.0)  # fmt: skip
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(1600, log_interval=1)  # eight Pendulum episodes of 200 steps, each drawn Env's or the blend's
    outcome = model._outcome
    assert outcome.blocks >= 1 and np.isfinite(outcome.last_z)
    with open(tmp_path / "progress.csv") as f:
        last = list(csv.DictReader(f))[-1]
    assert float(last["rollout/trust_outcome"]) == model.policy.outcome_scale == outcome.scale
    assert float(last["rollout/outcome_z"]) == pytest.approx(outcome.last_z)
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(8)]))
    model.policy.outcome_scale = 1.0
    followed = model.policy._predict(obs, deterministic=True)
    model.policy.outcome_scale = 0.0  # the ladder's end: the blend is Env's actor
    with th.no_grad():
        assert th.allclose(model.policy._predict(obs, deterministic=True), model.actor(obs, deterministic=True))
    assert not th.allclose(followed, model.actor(obs, deterministic=True))
    outcome.stage = 2
    model.save(tmp_path / "m")
    loaded = HandoverCAIR.load(tmp_path / "m")
    assert loaded._outcome.stage == 2 and loaded.policy.outcome_scale == 0.25
    with pytest.warns(UserWarning, match="trained with outcome_window=2.*HandoverCAIR"):
        CAIR.load(tmp_path / "m")
