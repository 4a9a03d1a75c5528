"""The learnability ladder's rewards: the dense shaped reward and the teacher's signal as the reward."""

import gymnasium as gym
import numpy as np
import pytest

import sb3_cair  # noqa: F401
from sb3_cair.envs.rewards import DenseShapedReward, FeedbackAsReward
from sb3_cair.teachers import PushTeacher


def test_dense_reward_is_minus_the_two_distances_and_zero_at_a_goal():
    env = DenseShapedReward(gym.make("RobotPushMulti-v0"), ball_weight=2.0, gripper_weight=0.5)
    env.reset(seed=3)
    for _ in range(5):
        _, reward, _, _, info = env.step(env.action_space.sample())
        state = env.unwrapped.push_state()
        to_goal = np.min(np.linalg.norm(state.goals[:, :2] - state.ball_pos[:2], axis=1))
        to_ball = np.linalg.norm(state.gripper_pos[:2] - state.ball_pos[:2])
        assert reward == pytest.approx(-(2.0 * to_goal + 0.5 * to_ball)) and info["task_reward"] == -1.0
    goal = env.unwrapped.goal_positions[2]
    env.unwrapped.set_ball_position(goal[:2])
    _, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert reward == 0.0 and info["task_reward"] == 0.0 and info["is_success"] and not terminated  # (reading A)
    with pytest.raises(ValueError, match="push_state"):
        DenseShapedReward(gym.make("Pendulum-v1"))


def test_feedback_as_reward_is_the_teachers_signal_and_needs_a_teacher():
    teacher = PushTeacher(gym.make("RobotPushMultiReach-v0"))
    env = FeedbackAsReward(teacher)
    env.reset(seed=0)
    seen = set()
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward == info["feedback"] and info["task_reward"] in (-1.0, 0.0)
        seen.add(reward)
        if terminated or truncated:
            env.reset()
    assert seen <= {-1.0, 0.0, 1.0} and -1.0 in seen
    bare = FeedbackAsReward(gym.make("RobotPushMultiReach-v0"))
    bare.reset(seed=0)
    with pytest.raises(ValueError, match="around a teacher"):
        bare.step(bare.action_space.sample())


def test_without_ball_rotation_drops_the_balls_angles_and_spin_and_nothing_else():
    from sb3_cair.envs.observations import BALL_ROTATION, WithoutBallRotation

    plain, wrapped = gym.make("RobotPushMultiReach-v0"), WithoutBallRotation(PushTeacher(gym.make("RobotPushMultiReach-v0")))
    assert wrapped.observation_space.shape == (31,) and wrapped.observation_space.contains(wrapped.reset(seed=5)[0])
    full, _ = plain.reset(seed=5)
    kept = [i for i in range(37) if i not in BALL_ROTATION]
    for _ in range(5):
        action = plain.action_space.sample()
        full, _, _, _, _ = plain.step(action)
        obs, _, _, _, info = wrapped.step(action)
        np.testing.assert_array_equal(obs, full[kept])  # the same simulation, the teacher still judging it
        assert info["feedback"] in (-1, 0, 1)
    goal = WithoutBallRotation(gym.make("RobotPushMultiReachGoal-v0"))
    observation, _ = goal.reset(seed=5)
    assert goal.observation_space["observation"].shape == (19,) and observation["desired_goal"].shape == (12,)
    assert goal.observation_space.contains(observation)
    with pytest.raises(ValueError, match="Robot Push Multi's observation"):
        WithoutBallRotation(gym.make("Pendulum-v1"))
