"""
Rewards for the learnability ladder of Robot Push Multi (what limits the task: see the results pages): wrappers that
replace the task's reward seen by the learner, leaving its success rule, termination and ``info`` as they are.

- :class:`DenseShapedReward`: minus the ball's distance to its nearest goal and the gripper's to the ball (metres),
  so that every step says how far the task is from done: is the task learnable by SAC at this budget at all?
- :class:`FeedbackAsReward`: the teacher's signal of each step (``info["feedback"]``, -1 / 0 / +1) as the reward: how
  much of the task a teacher's signal carries for a learner that chooses its own actions.

Each keeps the task's reward in ``info["task_reward"]``. In rl-zoo3 they go in ``env_wrapper`` after the teacher,
outside the Monitor, so the evaluations' returns and success stay the task's:

    >>> import gymnasium as gym
    >>> import sb3_cair
    >>> from sb3_cair.envs.rewards import DenseShapedReward
    >>> env = DenseShapedReward(gym.make("RobotPushMultiReach-v0"))
    >>> _ = env.reset(seed=0)
    >>> _, reward, _, _, info = env.step(env.action_space.sample())
    >>> bool(reward < 0) and info["task_reward"] == -1.0
    True
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.common.feedback import FEEDBACK_KEY, validate_feedback

TASK_REWARD_KEY = "task_reward"


class DenseShapedReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Reward ``-(ball_weight * d(ball, nearest goal) + gripper_weight * d(gripper, ball))`` (metres) on Robot Push
    Multi, 0 on the step the ball is at a goal; the task's reward is kept in ``info["task_reward"]``.

    :param env: a Robot Push Multi env (its ``unwrapped.push_state()`` is read)
    :param ball_weight: the weight of the ball's distance to its nearest goal
    :param gripper_weight: the weight of the gripper's distance to the ball
    """

    def __init__(self, env: gym.Env, ball_weight: float = 1.0, gripper_weight: float = 1.0):
        gym.utils.RecordConstructorArgs.__init__(self, ball_weight=ball_weight, gripper_weight=gripper_weight)
        gym.Wrapper.__init__(self, env)
        if not callable(getattr(env.unwrapped, "push_state", None)):
            raise ValueError(f"DenseShapedReward reads Robot Push Multi's push_state(); {env.unwrapped} has none.")
        self.ball_weight, self.gripper_weight = float(ball_weight), float(gripper_weight)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        state = self.env.unwrapped.push_state()  # type: ignore[attr-defined]
        if state.goal_index is not None:
            shaped = 0.0
        else:
            to_goal = float(np.min(np.linalg.norm(state.goals[:, :2] - state.ball_pos[:2], axis=1)))
            to_ball = float(np.linalg.norm(state.gripper_pos[:2] - state.ball_pos[:2]))
            shaped = -(self.ball_weight * to_goal + self.gripper_weight * to_ball)
        return obs, shaped, terminated, truncated, {**info, TASK_REWARD_KEY: float(reward)}


class FeedbackAsReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Reward = the teacher's feedback of the step (``info[key]``: -1, 0 silent, +1), read through the feedback contract;
    the task's reward is kept in ``info["task_reward"]``. Wrap it around a teacher.

    :param env: an env wrapped by a teacher
    :param key: the ``info`` key the teacher writes
    """

    def __init__(self, env: gym.Env, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, key=key)
        gym.Wrapper.__init__(self, env)
        self.key = key

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.key not in info:
            raise ValueError(f"FeedbackAsReward needs info[{self.key!r}]: wrap it around a teacher (sb3_cair.teachers).")
        feedback = validate_feedback(info[self.key], self.key, where=" (FeedbackAsReward)")
        return obs, float(feedback), terminated, truncated, {**info, TASK_REWARD_KEY: float(reward)}
