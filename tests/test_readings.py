"""The two readings of Robot Push Multi (A: judged at the end; B: the episode ends at a goal), what the task reports
of the ball, HER on episodes that end early, and evaluations that record what happened to the ball."""

import csv

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair.common.evaluation import InfoEvalCallback
from sb3_cair.envs import BALL_INFO_KEYS, ROBOT_PUSH_MULTI_IDS, RobotPushMultiExpert
from sb3_cair.envs.robot_push_multi import BALL_RADIUS
from tests.conftest import SMALL

PAIRS = list(zip(ROBOT_PUSH_MULTI_IDS["A"], ROBOT_PUSH_MULTI_IDS["B"], strict=True))


@pytest.mark.parametrize(("id_a", "id_b"), PAIRS)
def test_reading_b_is_reading_a_until_the_ball_reaches_a_goal(id_a, id_b):
    env_a, env_b = gym.make(id_a), gym.make(id_b)
    assert env_a.spec.max_episode_steps == env_b.spec.max_episode_steps == 100
    assert env_a.observation_space == env_b.observation_space and env_a.action_space == env_b.action_space
    rng = np.random.default_rng(0)
    for seed in (0, 1):
        obs_a, _ = env_a.reset(seed=seed)
        obs_b, _ = env_b.reset(seed=seed)
        env_a.action_space.seed(seed)
        for _ in range(100):
            action = env_a.action_space.sample() if rng.random() < 0.5 else _expert_action(env_a, obs_a)
            obs_a, r_a, term_a, trunc_a, info_a = env_a.step(action)
            obs_b, r_b, term_b, trunc_b, info_b = env_b.step(action)
            for part_a, part_b in zip(_parts(obs_a), _parts(obs_b), strict=True):
                np.testing.assert_array_equal(part_a, part_b)
            assert r_a == r_b and info_a == info_b and trunc_a == trunc_b and not term_a
            if info_b["is_success"]:
                assert term_b and r_b == 0.0 and info_b["is_success"] == 1.0 and info_b["steps_at_goal"] == 1.0
                break
            assert not term_b and r_b == -1.0
        else:
            assert trunc_b and not term_b


def _parts(obs):
    return list(obs.values()) if isinstance(obs, dict) else [obs]


def _expert_action(env, obs):
    task = env.unwrapped
    flat = obs if not isinstance(obs, dict) else np.concatenate([obs["observation"], obs["desired_goal"]])
    action = RobotPushMultiExpert()(flat)
    if isinstance(env.action_space, gym.spaces.Discrete):
        from sb3_cair.envs.discrete import _find_discretizer

        return _find_discretizer(env).nearest(action)
    assert task is not None
    return action


def test_expert_ends_reading_b_episodes_at_the_goal_and_holds_the_ball_there_in_a():
    expert = RobotPushMultiExpert()
    env_a, env_b = gym.make("RobotPushMulti-v0"), gym.make("RobotPushMultiReach-v0")
    obs, _ = env_b.reset(seed=3)
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env_b.step(expert(obs))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and steps < 40 and info["is_success"] == 1.0 and reward == 0.0
    obs, _ = env_a.reset(seed=3)
    for _ in range(100):
        obs, _, terminated, truncated, info = env_a.step(expert(obs))
        assert not terminated
    assert truncated and info["is_success"] == 1.0 and info["ever_at_goal"] == 1.0
    assert info["steps_at_goal"] > 50 and info["ball_off_table"] == 0.0


def test_ball_info_counts_over_the_episode_and_resets():
    env = gym.make("RobotPushMulti-v0")
    env.reset(seed=0)
    task = env.unwrapped
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert {key: info[key] for key in BALL_INFO_KEYS} == dict.fromkeys(BALL_INFO_KEYS, 0.0)
    task.set_ball_position(task.goal_positions[2, :2])
    for _ in range(3):
        _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["is_success"] == 1.0 and info["ever_at_goal"] == 1.0 and info["steps_at_goal"] == 3.0
    # pushed off the table's far edge (x = 1.55): it falls, and "off the table" stays for the episode
    task.set_ball_position(np.array([1.54, 0.75]), velocity=np.array([1.0, 0.0]))
    for _ in range(10):
        _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert task.push_state().ball_pos[2] < task.task.height_offset - BALL_RADIUS
    assert info["ball_off_table"] == 1.0 and info["ever_at_goal"] == 1.0 and info["is_success"] == 0.0
    _, info = env.reset(seed=1)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["ever_at_goal"] == info["steps_at_goal"] == info["ball_off_table"] == 0.0


def test_terminate_at_goal_is_checked():
    with pytest.raises(ValueError, match="terminate_at_goal must be True"):
        gym.make("RobotPushMulti-v0", terminate_at_goal="yes")


def _next(new_obs, done, infos):
    """The observation after the step, as SB3's ``_store_transition`` stores it (the vec env has already reset)."""
    if not done[0]:
        return new_obs
    return {key: value[None] for key, value in infos[0]["terminal_observation"].items()}


def test_her_on_reading_b_keeps_episodes_that_end_early_apart():
    # SB3's HerReplayBuffer with episodes of different lengths (most end at a goal): its 'future' goals come from
    # the same episode, the relabelled rewards follow the task's rule, and the real terminal steps keep done = 1.
    env = make_vec_env("RobotPushMultiReachGoal-v0", n_envs=1, seed=0)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=10**6,
                replay_buffer_kwargs=dict(goal_selection_strategy="future", n_sampled_goal=4),
                policy_kwargs=SMALL, seed=0)  # fmt: skip
    expert, rng = RobotPushMultiExpert(), np.random.default_rng(0)
    obs, lengths, length = env.reset(), [], 0
    while len(lengths) < 12:
        flat = np.concatenate([obs["observation"], obs["desired_goal"]], axis=1)
        action = expert(flat) if rng.random() < 0.8 else env.action_space.sample()[None]
        new_obs, reward, done, infos = env.step(action)
        model.replay_buffer.add(obs, _next(new_obs, done, infos), action, reward, done, infos)
        obs, length = new_obs, length + 1
        if done[0]:
            lengths.append(length)
            length = 0
    buffer = model.replay_buffer
    assert min(lengths) < 100 and sum(lengths) == buffer.pos
    ends = np.cumsum(lengths)
    starts = ends - lengths
    np.testing.assert_array_equal(buffer.ep_start[: buffer.pos, 0], np.repeat(starts, lengths))
    np.testing.assert_array_equal(buffer.ep_length[: buffer.pos, 0], np.repeat(lengths, lengths))
    # 'future' goals: the ball position after a step of the same episode, at or after the transition's own
    indices = np.arange(buffer.pos)
    goals = buffer._sample_goals(indices, np.zeros(buffer.pos, dtype=int))
    achieved_after = buffer.next_observations["achieved_goal"][: buffer.pos, 0]
    episode_of = np.searchsorted(ends, indices, side="right")
    for index, goal in zip(indices, goals, strict=True):
        first, last = index, ends[episode_of[index]]
        assert np.any(np.all(achieved_after[first:last] == goal, axis=1)), f"transition {index}"
    # relabelled rewards follow the task's rule; the real terminal steps (ball at a goal) keep done = 1
    task = env.envs[0].unwrapped
    batch = buffer.sample(1000, env=None)
    for goal, achieved, reward in zip(batch.observations["desired_goal"].numpy(),
                                      batch.next_observations["achieved_goal"].numpy(), batch.rewards.numpy(),
                                      strict=True):  # fmt: skip
        assert float(reward[0]) == float(task.compute_reward(achieved, goal, None))
    terminal = buffer.dones[: buffer.pos, 0] == 1
    assert terminal.sum() == sum(1 for n in lengths if n < 100)
    assert np.all(buffer.rewards[: buffer.pos, 0][terminal] == 0.0)


def test_info_eval_callback_records_the_ball_and_resumes(tmp_path):
    def make():
        return Monitor(gym.make("RobotPushMultiReach-v0"), info_keywords=BALL_INFO_KEYS)

    eval_env = make_vec_env(make, n_envs=1, seed=5)
    callback = InfoEvalCallback(eval_env, info_keys=BALL_INFO_KEYS, n_eval_episodes=3, eval_freq=100,
                                log_path=str(tmp_path), verbose=0)  # fmt: skip
    model = SAC("MlpPolicy", make_vec_env(make, n_envs=1, seed=0), learning_starts=50, batch_size=32,
                policy_kwargs=SMALL, seed=0)  # fmt: skip
    model.learn(300, callback=callback)
    with np.load(tmp_path / "evaluations.npz") as data:
        saved = {key: data[key] for key in data}
    assert list(saved["timesteps"]) == [100, 200, 300]
    for key in ("successes", "ever_at_goal", "steps_at_goal", "ball_off_table"):
        assert saved[key].shape == (3, 3)
    assert "is_success" not in saved and "trust_mean" not in saved  # SAC blends nothing
    # the learner's own estimates, one per evaluation: SAC's critic and entropy coefficient, no Teach
    assert saved["q_mean"].shape == (3,) and saved["ent_coef"].shape == (3,)
    assert "teach_q_mean" not in saved and "teach_ent_coef" not in saved
    assert np.all(saved["ent_coef"] > 0.0) and saved["ent_coef"][0] != saved["ent_coef"][-1]  # learned, moving
    assert np.isfinite(saved["q_mean"]).all()
    assert np.all(saved["ever_at_goal"] >= saved["successes"])  # reading B: success means the ball was at a goal
    np.testing.assert_array_equal(saved["steps_at_goal"], saved["successes"])  # it ends on the first step there
    assert np.all(np.isin(saved["ball_off_table"], [0.0, 1.0]))
    # a resumed run keeps the evaluations up to its checkpoint, and adds its own after them
    resumed = InfoEvalCallback(eval_env, info_keys=BALL_INFO_KEYS, n_eval_episodes=3, eval_freq=100,
                               log_path=str(tmp_path / "resumed"), verbose=0)  # fmt: skip
    assert resumed.resume(tmp_path / "evaluations.npz", up_to_timesteps=200) == 2
    model.learn(100, callback=resumed, reset_num_timesteps=False)
    with np.load(tmp_path / "resumed" / "evaluations.npz") as data:
        assert list(data["timesteps"]) == [100, 200, 400]
        np.testing.assert_array_equal(data["ever_at_goal"][:2], saved["ever_at_goal"][:2])
        assert data["ball_off_table"].shape == (3, 3)
        np.testing.assert_array_equal(data["q_mean"][:2], saved["q_mean"][:2])
        assert data["q_mean"].shape == data["ent_coef"].shape == (3,)


def test_reading_the_learners_leaves_training_unchanged(tmp_path):
    """The critics' readings take no random numbers: SAC trained with InfoEvalCallback ends with the parameters it
    has with SB3's own EvalCallback. And q_mean is the critic's value of the actor's action on the states the
    evaluation visited (an untrained SAC, so that the evaluated networks are the final ones)."""
    import torch as th
    from stable_baselines3.common.callbacks import EvalCallback

    from sb3_cair.common.checkpoints import restart_seed

    def make():
        return Monitor(gym.make("RobotPushMultiReach-v0"), info_keywords=BALL_INFO_KEYS)

    def train(callback_class, learning_starts=50, **kwargs):
        eval_env = make_vec_env(make, n_envs=1, seed=5)
        folder = tmp_path / f"{callback_class.__name__}_{learning_starts}"
        callback = callback_class(eval_env, n_eval_episodes=2, eval_freq=100, log_path=str(folder), verbose=0, **kwargs)
        model = SAC("MlpPolicy", make_vec_env(make, n_envs=1, seed=0), learning_starts=learning_starts,
                    batch_size=32, policy_kwargs=SMALL, seed=0)  # fmt: skip
        if callback_class is InfoEvalCallback and learning_starts == 50:
            model.set_logger(configure(str(tmp_path / "progress"), ["csv"]))
        return model.learn(200, callback=callback), folder / "evaluations.npz"

    ours, _ = train(InfoEvalCallback, info_keys=BALL_INFO_KEYS)
    sb3, _ = train(EvalCallback)
    # logged with the evaluation's own line (before EvalCallback dumps it), as eval/mean_reward
    with open(tmp_path / "progress" / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    evaluation_rows = [row for row in rows if row.get("eval/mean_reward")]
    assert len(evaluation_rows) == 2 and all(row["eval/q_mean"] and row["eval/ent_coef"] for row in evaluation_rows)
    for name, value in ours.policy.state_dict().items():
        assert th.equal(value, sb3.policy.state_dict()[name]), name

    untrained, evaluations = train(InfoEvalCallback, learning_starts=10**6, info_keys=BALL_INFO_KEYS, eval_seed=3)
    eval_env = make_vec_env(make, n_envs=1, seed=5)
    eval_env.seed(restart_seed(3, 200))  # the last evaluation's episodes, as the callback seeded them
    obs, visited, episodes = eval_env.reset(), [], 0
    while episodes < 2:
        visited.append(obs[0])
        obs, _, done, _ = eval_env.step(untrained.predict(obs, deterministic=True)[0])
        episodes += int(done[0])
    observations = th.as_tensor(np.stack(visited))
    with th.no_grad():
        actions = untrained.actor(observations, deterministic=True)
        expected = float(th.cat(untrained.critic(observations, actions), 1).min(1).values.mean())
    with np.load(evaluations) as data:
        assert data["q_mean"].shape == (2,)
        assert data["q_mean"][-1] == pytest.approx(expected, rel=1e-5)
        assert data["ent_coef"][-1] == pytest.approx(float(th.exp(untrained.log_ent_coef.detach())))


def test_info_eval_callback_records_cairs_trust_per_episode(tmp_path):
    """A blending policy's evaluations keep each episode's mean trust (``trust_mean``), within [0, kappa]; a resumed
    run keeps the earlier rows, and its own follow the policy it evaluates (kappa 0: no trust at all)."""
    from sb3_cair import CAIR
    from sb3_cair.teachers import PushTeacher

    def make():
        return Monitor(gym.make("RobotPushMultiReach-v0"), info_keywords=BALL_INFO_KEYS)

    eval_env = make_vec_env(make, n_envs=1, seed=5)
    callback = InfoEvalCallback(eval_env, info_keys=BALL_INFO_KEYS, n_eval_episodes=3, eval_freq=100,
                                log_path=str(tmp_path), verbose=0)  # fmt: skip
    model = CAIR("MlpPolicy", PushTeacher(gym.make("RobotPushMultiReach-v0")), kappa=0.5, learning_starts=50,
                 batch_size=32, policy_kwargs=SMALL, seed=0)  # fmt: skip
    model.learn(200, callback=callback)
    with np.load(tmp_path / "evaluations.npz") as data:
        trust = data["trust_mean"]
    assert trust.shape == (2, 3) and np.all((trust >= 0.0) & (trust <= 0.5)) and trust.max() > 0.0
    with np.load(tmp_path / "evaluations.npz") as data:  # both learners' estimates, Teach's coefficient fixed
        for key in ("q_mean", "ent_coef", "teach_q_mean", "teach_ent_coef"):
            assert data[key].shape == (2,) and np.isfinite(data[key]).all(), key
        np.testing.assert_allclose(data["teach_ent_coef"], model.teach_ent_coef)
        assert not np.allclose(data["q_mean"], data["teach_q_mean"])  # two critics, not one read twice
    resumed = InfoEvalCallback(eval_env, info_keys=BALL_INFO_KEYS, n_eval_episodes=3, eval_freq=100,
                               log_path=str(tmp_path / "resumed"), verbose=0)  # fmt: skip
    assert resumed.resume(tmp_path / "evaluations.npz", up_to_timesteps=100) == 1
    model.kappa = 0.0
    model.learn(100, callback=resumed, reset_num_timesteps=False)
    with np.load(tmp_path / "resumed" / "evaluations.npz") as data:
        assert list(data["timesteps"]) == [100, 300]
        np.testing.assert_array_equal(data["trust_mean"][0], trust[0])
        np.testing.assert_array_equal(data["trust_mean"][1], np.zeros(3))


def test_info_eval_callback_says_what_is_missing(tmp_path):
    eval_env = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    callback = InfoEvalCallback(eval_env, info_keys=("ever_at_goal",), n_eval_episodes=1, eval_freq=10,
                                log_path=str(tmp_path), verbose=0)  # fmt: skip
    model = SAC("MlpPolicy", "Pendulum-v1", learning_starts=10**6, policy_kwargs=SMALL, seed=0)
    with pytest.raises(KeyError, match="has no 'ever_at_goal'"):
        model.learn(10, callback=callback)
    with pytest.raises(ValueError, match="info key names other than"):
        InfoEvalCallback(eval_env, info_keys=("results",))
    (tmp_path / "other.npz").write_bytes(b"")
    np.savez(tmp_path / "other.npz", weights=np.zeros(3))
    with pytest.raises(ValueError, match=r"not an evaluations\.npz"):
        callback.resume(tmp_path / "other.npz", 10)
