"""Robot Push Multi: registration, checks, reward rule, goal variant, seeding, expert, bad input, rendering."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair import CAIR
from sb3_cair.envs.expert import RobotPushMultiExpert, split_flat_observation
from sb3_cair.envs.robot_push_multi import GOAL_OFFSET
from sb3_cair.teachers import CallableTeacher
from tests.conftest import SMALL

IDS = ["RobotPushMulti-v0", "RobotPushMultiGoal-v0"]


def test_fetch_robot_works_with_installed_mujoco():
    # MuJoCo >= 3.12 breaks Gymnasium-Robotics' Fetch envs (AssertionError in set_joint_qpos); pyproject pins <3.12.
    for env_id in ["FetchPush-v4", "RobotPushMulti-v0"]:
        env = gym.make(env_id)
        env.reset(seed=0)
        env.step(env.action_space.sample())
    assert tuple(int(x) for x in mujoco.__version__.split(".")[:2]) < (3, 12)


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    # SB3 checks a GoalEnv's compute_reward, which Gymnasium wrappers (TimeLimit) do not forward
    sb3_check_env(env.unwrapped if env_id.endswith("Goal-v0") else env, warn=True)
    gym_check_env(gym.make(env_id).unwrapped, skip_render_check=True)


def test_spaces_and_time_limit():
    env = gym.make("RobotPushMulti-v0")
    assert env.observation_space.shape == (37,) and env.action_space.shape == (2,)
    assert env.spec.max_episode_steps == 100
    env.reset(seed=0)
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        assert not terminated and reward in (0.0, -1.0) and "is_success" in info
    assert truncated


def _ball_at(env, xy):
    u = env.unwrapped
    u.set_ball_position(xy)
    obs = u._get_obs()
    return float(u.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})), u


def test_reward_is_zero_exactly_near_a_goal():
    env = gym.make("RobotPushMultiGoal-v0")
    env.reset(seed=0)
    u = env.unwrapped
    goals, centre = u.goal_positions[:, :2], u.initial_gripper_xpos[:2]
    for goal in goals:
        assert _ball_at(env, goal)[0] == 0.0
        assert _ball_at(env, goal + np.array([0.049, 0.0]))[0] == 0.0
        assert _ball_at(env, goal + np.array([0.0, -0.051]))[0] == -1.0
    for a, b in [(0, 1), (0, 2), (1, 3), (2, 3)]:
        assert _ball_at(env, (goals[a] + goals[b]) / 2)[0] == -1.0  # between two corners
    assert _ball_at(env, centre)[0] == -1.0
    assert np.allclose(np.abs(goals - centre), GOAL_OFFSET)


def test_reward_through_step_and_is_success():
    env = gym.make("RobotPushMulti-v0")
    env.reset(seed=0)
    u = env.unwrapped
    u.set_ball_position(u.goal_positions[3, :2])
    _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))  # the gripper is far, the ball stays
    assert reward == 0.0 and info["is_success"] == 1.0
    assert u.push_state().goal_index == 3
    u.set_ball_position(u.initial_gripper_xpos[:2] + np.array([0.08, 0.0]))
    _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert reward == -1.0 and info["is_success"] == 0.0 and u.push_state().goal_index is None


def test_compute_reward_is_vectorized_and_her_relabelling_is_valid():
    env = gym.make("RobotPushMultiGoal-v0").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    balls = env.initial_gripper_xpos + rng.uniform(-0.2, 0.2, size=(500, 3)) * [1, 1, 0]
    achieved = np.tile(balls, 4)
    desired = np.tile(env.goal, (500, 1))
    rewards = env.compute_reward(achieved, desired, [{}] * 500)
    assert rewards.shape == (500,)
    expected = -(np.linalg.norm(balls[:, None, :] - env.goal_positions[None], axis=-1).min(axis=1) > 0.05).astype(np.float32)
    np.testing.assert_array_equal(rewards, expected.astype(np.float32))
    assert not hasattr(gym.make("RobotPushMulti-v0").unwrapped, "compute_reward")  # the flat env is no GoalEnv
    # HER replaces desired_goal by a later achieved_goal: the same ball position is a success
    assert np.all(env.compute_reward(achieved, achieved, [{}] * 500) == 0.0)


def test_flat_and_goal_variants_agree():
    flat, goal = gym.make("RobotPushMulti-v0"), gym.make("RobotPushMultiGoal-v0")
    obs_f, _ = flat.reset(seed=5)
    obs_g, _ = goal.reset(seed=5)
    rng = np.random.default_rng(1)
    expert = RobotPushMultiExpert()
    for t in range(60):
        np.testing.assert_array_equal(obs_f, np.concatenate([obs_g["observation"], obs_g["desired_goal"]]))
        action = expert(obs_f) if t % 2 else rng.uniform(-1, 1, 2).astype(np.float32)
        obs_f, r_f, *_ = flat.step(action)
        obs_g, r_g, _, _, info = goal.step(action)
        assert r_f == r_g == goal.unwrapped.compute_reward(obs_g["achieved_goal"], obs_g["desired_goal"], info)


def test_seeded_resets_reproduce():
    env = gym.make("RobotPushMulti-v0")
    first = [env.reset(seed=s)[0] for s in range(5)]
    again = [env.reset(seed=s)[0] for s in range(5)]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    balls = np.array([split_flat_observation(o)["ball_pos"] for o in first])
    assert len({tuple(b) for b in balls.round(6)}) == 5  # different seeds, different balls
    grips = np.array([split_flat_observation(o)["gripper_pos"] for o in first])
    assert np.allclose(grips, grips[0], atol=1e-6)  # the gripper always starts at the same place


def test_ball_starts_in_the_middle_never_in_a_goal():
    env = gym.make("RobotPushMulti-v0")
    for seed in range(200):
        obs, _ = env.reset(seed=seed)
        parts = split_flat_observation(obs)
        centre = env.unwrapped.initial_gripper_xpos
        assert np.all(np.abs(parts["ball_pos"][:2] - centre[:2]) <= 0.1 + 1e-9)
        assert np.linalg.norm(parts["goals"] - parts["ball_pos"], axis=1).min() > 0.05


def test_expert_succeeds():
    env = gym.make("RobotPushMulti-v0")
    expert = RobotPushMultiExpert()
    for seed in range(5):
        obs, _ = env.reset(seed=100 + seed)
        for _ in range(100):
            obs, _, _, _, info = env.step(expert.predict(obs, deterministic=True)[0])
        assert info["is_success"] == 1.0, seed
    assert expert(np.stack([obs, obs])).shape == (2, 2)


def test_bad_actions():
    env = gym.make("RobotPushMulti-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4, dtype=np.float32))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    # out of range is clipped, as in Fetch
    a, b = gym.make("RobotPushMulti-v0"), gym.make("RobotPushMulti-v0")
    a.reset(seed=1)
    b.reset(seed=1)
    np.testing.assert_allclose(a.step(np.array([5.0, -7.0]))[0], b.step(np.array([1.0, -1.0]))[0])
    with pytest.raises(TypeError):
        gym.make("RobotPushMulti-v0", no_such_option=1)


def test_push_state_sees_contact():
    env = gym.make("RobotPushMulti-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert not u.push_state().contact
    u.set_ball_position(u.initial_gripper_xpos[:2] + np.array([0.06, 0.0]))
    for _ in range(5):
        env.step(np.array([0.5, 0.0], dtype=np.float32))
        if u.push_state().contact:
            break
    state = u.push_state()
    assert state.contact and state.ball_vel[0] > 0


def test_render_rgb_array_headless():
    env = gym.make("RobotPushMulti-v0", render_mode="rgb_array", width=96, height=96)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (96, 96, 3) and frame.std() > 5
    env.close()


def _ball_pixels(frame: np.ndarray) -> int:
    """Pixels of the ball's red (translucent robot over it or not); the goals are green, the table white."""
    f = frame.astype(int)
    return int((np.minimum(f[..., 0] - f[..., 1], f[..., 0] - f[..., 2]) > 40).sum())


def test_top_view_shows_the_ball_under_the_arm_and_changes_nothing_else():
    from sb3_cair.envs import RobotPushMultiExpert

    frames, observations = {}, {}
    for view in ("top", "behind"):
        env = gym.make("RobotPushMulti-v0", render_mode="rgb_array", view=view)
        obs, _ = env.reset(seed=3)
        expert, seen = RobotPushMultiExpert(), [obs]
        for _ in range(14):  # the gripper has pushed the ball into a goal and is next to it
            obs, *_ = env.step(expert(obs))
            seen.append(obs)
        state = env.unwrapped.task.push_state()
        assert np.linalg.norm(state.gripper_pos[:2] - state.ball_pos[:2]) < 0.1
        frames[view], observations[view] = env.render(), np.array(seen)
        env.close()
    np.testing.assert_array_equal(observations["top"], observations["behind"])  # a view, not a different task
    # Seen from behind, the arm hides the ball (what is left of that colour is the robot's own red trim).
    assert _ball_pixels(frames["top"]) > 300 and _ball_pixels(frames["behind"]) < 100
    with pytest.raises(ValueError, match="view"):
        gym.make("RobotPushMulti-v0", view="side")


def _gripper_pixels(frame: np.ndarray) -> int:
    """Pixels of the fingers' orange (lit: yellow to orange), which nothing else in the top view has."""
    f = frame.astype(int)
    return int(((f[..., 0] > 150) & (f[..., 1] > 100) & (f[..., 2] < 100)).sum())


def test_top_view_never_hides_the_ball_and_shows_the_gripper():
    from sb3_cair.envs import RobotPushMultiExpert

    env = gym.make("RobotPushMulti-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    expert, ball, gripper = RobotPushMultiExpert(), [], []
    for t in range(31):  # the gripper comes over the ball, lines up behind it and pushes it into a goal
        obs, *_ = env.step(expert(obs))
        if t in (5, 12, 20, 30):
            frame = env.render()
            ball.append(_ball_pixels(frame))
            gripper.append(_gripper_pixels(frame))
    env.close()
    # The ball shows as much under the arm as beside it (with a translucent arm it fell to 15% of its area).
    assert min(ball) > 300 and min(ball) / max(ball) > 0.8, ball
    assert min(gripper) > 0, gripper


def test_short_her_and_cair_runs():
    her = SAC(
        "MultiInputPolicy",
        gym.make("RobotPushMultiGoal-v0"),
        replay_buffer_class=HerReplayBuffer,
        learning_starts=200,
        batch_size=64,
        policy_kwargs=SMALL,
        seed=0,
    )
    her.learn(300)
    taught = CallableTeacher(gym.make("RobotPushMulti-v0"), lambda o, a, r, no, t, i: 1 if r == 0 else -1)
    cair = CAIR("MlpPolicy", taught, learning_starts=100, batch_size=64, policy_kwargs=SMALL, seed=0)
    cair.learn(300)
    assert her.num_timesteps == cair.num_timesteps == 300 and cair._teach_n_updates > 0


def test_observation_parts_match_fetch_exactly():
    from gymnasium_robotics.envs.fetch import MujocoFetchEnv

    env = gym.make("RobotPushMultiGoal-v0").unwrapped
    env.reset(seed=0)
    expert = RobotPushMultiExpert()
    for _ in range(30):
        flat = env._get_obs()
        env.step(expert(np.concatenate([flat["observation"], flat["desired_goal"]])))
        ours, fetchs = env.generate_mujoco_observations(), MujocoFetchEnv.generate_mujoco_observations(env)
        for a, b in zip(ours, fetchs, strict=True):
            np.testing.assert_array_equal(a, b)
