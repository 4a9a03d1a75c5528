"""
Heuristic teachers: rules a person could apply by watching the task.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.common.feedback import FEEDBACK_KEY
from sb3_cair.teachers.base import Teacher


def _require_observation_shape(env: gym.Env, shape: tuple[int, ...], teacher: str, task: str) -> None:
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box) or space.shape != shape:
        raise ValueError(f"{teacher} teaches {task} (a Box observation of shape {shape}); got the observation space {space}.")


def _require_env_id(env: gym.Env, prefix: str, teacher: str) -> None:
    env_id = env.spec.id if env.spec is not None else None
    if env_id is not None and not env_id.startswith(prefix):
        raise ValueError(f"{teacher} teaches {prefix}*, not {env_id}: choose a teacher for this task (see sb3_cair.teachers).")


class PendulumTeacher(Teacher):
    """
    A swing-up teacher for Gymnasium's ``Pendulum-v1``, for quick checks of the CAIR wiring. It judges only the
    direction of the torque, in the state the action was taken (``theta`` from upright, ``omega`` its speed):

    - near the top (``cos(theta) > upright_cos``): +1 if the torque opposes ``theta + damping * omega``
      (it balances), else -1;
    - elsewhere: +1 if the torque pumps energy towards that of resting upright, i.e. pushes the way the
      pendulum swings while its energy ``omega^2 / 2 + (3 g / 2) (cos(theta) - 1)`` is below 0, and against
      it once above, else -1.

    Following its +1 direction with full torque scores about -134 per episode (10 seeds), a good swing-up.

    :param env: a ``Pendulum-v1`` environment
    :param upright_cos: ``cos(theta)`` above which the pendulum counts as near the top
    :param damping: weight of the speed in the balancing rule
    :param key: the ``info`` key to write
    """

    def __init__(self, env: gym.Env, upright_cos: float = 0.8, damping: float = 0.3, key: str = FEEDBACK_KEY):
        _require_observation_shape(env, (3,), "PendulumTeacher", "Pendulum-v1")
        gym.utils.RecordConstructorArgs.__init__(self, upright_cos=upright_cos, damping=damping, key=key)
        super().__init__(env, key=key)
        self.upright_cos = upright_cos
        self.damping = damping
        self.gravity = float(getattr(env.unwrapped, "g", 10.0))

    def wanted_direction(self, obs: Any) -> float:
        """The sign of the torque this teacher approves of in ``obs`` (+1 or -1)."""
        cos_theta, sin_theta, omega = (float(x) for x in obs)
        if cos_theta > self.upright_cos:
            return -1.0 if np.arctan2(sin_theta, cos_theta) + self.damping * omega > 0 else 1.0
        energy = omega**2 / 2 + 1.5 * self.gravity * (cos_theta - 1.0)
        return 1.0 if omega * -energy >= 0 else -1.0

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        torque = float(np.asarray(action).reshape(-1)[0])
        return 1 if torque * self.wanted_direction(obs) > 0 else -1


class SeeableTeacher(Teacher):
    """
    The "seeable" teacher for ``BipedalWalker-v3`` (the paper's; rule and thresholds from the authors' code).
    On the observation after the step, it gives +1 when the walker visibly walks, else -1:

    - it moves forward at a human-perceptible speed: ``obs[2] > min_speed`` (scaled hull x-velocity),
    - it is not dropping: ``obs[3] > min_vertical_speed`` (scaled hull y-velocity),
    - one leg is off the ground: ``obs[8] == 0 or obs[13] == 0`` (leg ground contacts), if
      ``require_leg_off_ground``,
    - it has not fallen: ``reward > fall_reward`` (a fall gives -100).

    Feedback on every step.

    :param env: a ``BipedalWalker-v3`` (or ``BipedalWalkerHardcore-v3``) environment
    :param min_speed: forward-speed threshold (0.1)
    :param min_vertical_speed: vertical-speed threshold (-0.1)
    :param require_leg_off_ground: whether one leg must be off the ground (True)
    :param fall_reward: rewards at or below this count as a fall (-90)
    :param key: the ``info`` key to write
    """

    def __init__(
        self,
        env: gym.Env,
        min_speed: float = 0.1,
        min_vertical_speed: float = -0.1,
        require_leg_off_ground: bool = True,
        fall_reward: float = -90.0,
        key: str = FEEDBACK_KEY,
    ):
        _require_observation_shape(env, (24,), "SeeableTeacher", "BipedalWalker-v3")
        _require_env_id(env, "BipedalWalker", "SeeableTeacher")
        gym.utils.RecordConstructorArgs.__init__(
            self,
            min_speed=min_speed,
            min_vertical_speed=min_vertical_speed,
            require_leg_off_ground=require_leg_off_ground,
            fall_reward=fall_reward,
            key=key,
        )
        super().__init__(env, key=key)
        self.min_speed = min_speed
        self.min_vertical_speed = min_vertical_speed
        self.require_leg_off_ground = require_leg_off_ground
        self.fall_reward = fall_reward

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        walking = (
            next_obs[2] > self.min_speed
            and next_obs[3] > self.min_vertical_speed
            and (not self.require_leg_off_ground or next_obs[8] == 0 or next_obs[13] == 0)
            and float(reward) > self.fall_reward
        )
        return 1 if walking else -1


class PushTeacher(Teacher):
    """
    The "push" teacher for Robot Push Multi: +1 while the robot pushes the ball, -1 otherwise.

    "Pushing", read from the simulator after the step (:meth:`RobotPushMultiGoalEnv.push_state`): the gripper
    touches the ball, or the ball moves (horizontal speed above ``min_ball_speed``) while the gripper is next
    to it (horizontal distance between the gripper and the ball's centre below ``near_distance``).

    :param env: a ``RobotPushMulti-v0`` or ``RobotPushMultiGoal-v0`` environment
    :param min_ball_speed: ball speed that counts as moving (m/s; 0.02)
    :param near_distance: gripper-to-ball-centre distance that counts as next to it (m; 0.06, the ball's
        radius 0.025 plus the fingers' half width and a margin)
    :param key: the ``info`` key to write
    """

    def __init__(self, env: gym.Env, min_ball_speed: float = 0.02, near_distance: float = 0.06, key: str = FEEDBACK_KEY):
        if not callable(getattr(env.unwrapped, "push_state", None)):
            raise ValueError(
                f"{type(self).__name__} teaches Robot Push Multi (an env with push_state()), "
                f"not {env.spec.id if env.spec else env}: choose a teacher for this task (see sb3_cair.teachers)."
            )
        gym.utils.RecordConstructorArgs.__init__(self, min_ball_speed=min_ball_speed, near_distance=near_distance, key=key)
        super().__init__(env, key=key)
        self.min_ball_speed = min_ball_speed
        self.near_distance = near_distance

    def is_pushing(self) -> bool:
        """Whether the robot pushes the ball now (see the class docstring)."""
        state = self.env.unwrapped.push_state()  # type: ignore[attr-defined]
        if state.contact:
            return True
        near = np.linalg.norm(state.gripper_pos[:2] - state.ball_pos[:2]) < self.near_distance
        return bool(near and np.linalg.norm(state.ball_vel[:2]) > self.min_ball_speed)

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        return 1 if self.is_pushing() else -1


class PushGoalTeacher(PushTeacher):
    """
    The "push + goal" (P+G) teacher for Robot Push Multi: :class:`PushTeacher`, plus +1 while the ball is at a
    goal (within the task's success distance).

    Takes the parameters of :class:`PushTeacher`.
    """

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        at_goal = self.env.unwrapped.push_state().goal_index is not None  # type: ignore[attr-defined]
        return 1 if at_goal or self.is_pushing() else -1


class GoalPushTeacher(PushTeacher):
    """
    The "goal-push" teacher for Robot Push Multi, a person's rule beyond the paper: "push it to a goal, then
    leave it". Read from the simulator after the step (:meth:`RobotPushMultiGoalEnv.push_state`):

    - +1 when the gripper moves the ball towards the goal nearest the ball: the gripper is at the ball (it
      touches it, or its horizontal distance to the ball's centre is below ``near_distance``) and the ball's
      horizontal velocity towards that goal is above ``min_goal_speed``;
    - +1 when the ball is at a goal (within the task's success distance) and the gripper does not touch it;
    - -1 otherwise (pushing the ball away from the goals, or past one, included).

    Its thresholds were fixed before any CAIR run used it, from the task's scales and the scripted expert's
    behaviour (``benchmarks/scripted_policies.py``, 40 episodes per policy, reset seeds 1000-1039;
    ``benchmarks/results/scripted_policies.json``). ``near_distance`` is the push teacher's (the ball's radius plus
    the fingers' half width and a margin). ``min_goal_speed``, 0.05 m/s (2 mm a step), is a quarter of the slowest
    push the expert makes (its gain floor 0.15: 0.19 m/s) and far below a push at full speed (1.25 m/s), and above
    the speeds of a ball nobody touches (10th to 90th percentile within 0.01 m/s of 0). With these the teacher
    approves 95% of the expert's steps on reading A, 62% of a pusher's that never slows (it loses the ball past a
    goal), 4% of a random policy's and 3% of a pusher's in a random direction.

    :param env: a Robot Push Multi environment (any reading, flat or goal variant)
    :param min_goal_speed: the ball's speed towards the nearest goal that counts as moving it there (m/s)
    :param near_distance: gripper-to-ball-centre distance that counts as at the ball (m)
    :param key: the ``info`` key to write
    """

    def __init__(self, env: gym.Env, min_goal_speed: float = 0.05, near_distance: float = 0.06, key: str = FEEDBACK_KEY):
        if not (np.isfinite(min_goal_speed) and min_goal_speed >= 0):
            raise ValueError(f"min_goal_speed must be a speed of 0 m/s or more, got {min_goal_speed!r}.")
        if not (np.isfinite(near_distance) and near_distance > 0):
            raise ValueError(f"near_distance must be a positive distance (m), got {near_distance!r}.")
        gym.utils.RecordConstructorArgs.__init__(self, min_goal_speed=min_goal_speed, near_distance=near_distance, key=key)
        super().__init__(env, near_distance=near_distance, key=key)
        self.min_goal_speed = min_goal_speed

    def speed_towards_goal(self, state: Any = None) -> float:
        """The ball's horizontal speed towards the goal nearest it (m/s; negative when it moves away), in ``state``
        (a :class:`PushState`; by default the simulator's now)."""
        if state is None:
            state = self.env.unwrapped.push_state()  # type: ignore[attr-defined]
        ball = state.ball_pos[:2]
        goals = state.goals[:, :2]
        gap = goals[np.argmin(np.linalg.norm(goals - ball, axis=1))] - ball
        return float(state.ball_vel[:2] @ gap / max(float(np.linalg.norm(gap)), 1e-9))

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        state = self.env.unwrapped.push_state()  # type: ignore[attr-defined]
        if state.goal_index is not None and not state.contact:
            return 1
        at_ball = state.contact or np.linalg.norm(state.gripper_pos[:2] - state.ball_pos[:2]) < self.near_distance
        return 1 if at_ball and self.speed_towards_goal(state) > self.min_goal_speed else -1
