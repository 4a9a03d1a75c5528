"""
Robot Push Multi: a Fetch robot pushes a ball to any one of four goals at the corners of its work area.

Built on Gymnasium-Robotics' Fetch robot (MuJoCo). Registered ids, reading A / reading B of the task (below):

- ``RobotPushMulti-v0`` / ``RobotPushMultiReach-v0``: a flat 37-D ``Box`` observation
  (:class:`RobotPushMultiEnv`), for SAC, TD3 and CAIR.
- ``RobotPushMultiGoal-v0`` / ``RobotPushMultiReachGoal-v0``: a Gymnasium-Robotics ``GoalEnv``
  (:class:`RobotPushMultiGoalEnv`) with Dict observations, for SB3's ``HerReplayBuffer``.
- ``RobotPushMultiDiscrete-v0`` / ``RobotPushMultiReachDiscrete-v0``: flat, 17 discrete actions
  (:mod:`sb3_cair.envs.discrete`), for DQN, DQN-TAMER and Deep TAMER.

**Task.** Reward 0 while the ball's centre is within ``distance_threshold`` (0.05 m, as in FetchPush) of any
of the four goals, -1 otherwise; ``info["is_success"]`` is 1.0 then. Episodes last 100 steps (time limit of
the registration: ``truncated`` at the limit).

**Two readings of the paper's text.** The paper gives the reward ("0 whilst the ball is at one of the four
goals") and reports a "success rate" without saying when success is judged. Both readings are registered, and
neither is chosen from results:

- *Reading A* (``terminate_at_goal=False``, the ids without ``Reach``): the episode never terminates early, and
  success is ``is_success`` at its last step (Fetch's convention): the ball must be *at* a goal after 100 steps.
- *Reading B* (``terminate_at_goal=True``, the ``Reach`` ids): identical except that the episode terminates
  (``terminated=True``, reward 0 on that step, ``is_success`` 1) on the first step the ball is within the
  success distance of a goal: bringing the ball to a goal is the whole task.

**What happens to the ball** is in every step's ``info`` (keys :data:`BALL_INFO_KEYS`), counted over the episode
so far, so the last step's info describes the episode: ``ever_at_goal`` (1.0 once the ball has been within the
success distance of a goal), ``steps_at_goal`` (steps that ended with the ball at a goal) and
``ball_off_table`` (1.0 once the ball has fallen off the table: its centre more than a radius below the
tabletop's resting height). Evaluations record them beside ``is_success``.

**Geometry.** The gripper starts at a fixed height above the table (ball height, so it can push), over the
centre of the work area ``c`` (FetchPush's start position). The goals are the corners ``c + (±0.15, ±0.15)``
on the table. The ball starts uniformly in ``c + [-0.1, 0.1]^2``, at least 0.07 m from the gripper; it is
then at least 0.07 m from every goal, so never inside one.

**Actions.** ``Box(-1, 1, (2,))``: the end effector's (x, y) displacement target; 1.0 is 5 cm per step (the
Fetch scaling, 25 Hz). Height and gripper are held (the gripper is closed, its height is servoed back to the
start height every step). Out-of-range actions are clipped, as in Fetch; a wrong shape or a non-finite value
is a ``ValueError``.

**Observations.** The 25-D Fetch observation (gripper position, ball position, ball relative to gripper,
finger positions, ball rotation, ball linear and angular velocity relative to the gripper, gripper velocity,
finger velocities; velocities times the 0.04 s step) followed by the four goal positions (12-D): 37-D.
The goal variant's ``observation`` is the 25-D part; ``desired_goal`` is the four goals (12-D) and
``achieved_goal`` the ball position repeated four times (12-D), so HER's relabelling (desired := a later
achieved) stays a valid goal set and the reward of pairs is the same rule.

**Teachers** read the simulator through :meth:`RobotPushMultiGoalEnv.push_state` (reach it with
``env.unwrapped.push_state()``), not private attributes.

**Rendering.** ``render_mode="rgb_array"`` works headless with ``MUJOCO_GL=egl`` (or ``osmesa`` with
libosmesa6 installed). ``view="top"`` (the default) looks straight down on the four goals with the arm drawn
faint, so it never hides the ball (red) or the goals (green discs), and the fingers orange with a yellow dot at the
grip point, so the gripper stands out: the view for a person teaching and for videos. ``view="behind"`` is the view
from behind the robot (the arm hides the ball while it pushes).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils.ezpickle import EzPickle

try:  # gymnasium-robotics prints a notice about its Adroit hand tasks on import; it is not about this task.
    import farama_notifications

    farama_notifications.notifications.get("gymnasium_robotics", {}).clear()
except ImportError:  # pragma: no cover
    pass
from gymnasium_robotics.envs.fetch import MujocoFetchEnv
from gymnasium_robotics.utils import rotations

MODEL_XML_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets", "robot_push_multi.xml")

#: Half the side of the square whose corners are the goals, around the gripper's start (m).
GOAL_OFFSET = 0.15
#: Half the side of the square the ball starts in (m).
BALL_RANGE = 0.10
#: The ball never starts closer than this to the gripper (m).
BALL_MIN_GRIPPER_DISTANCE = 0.07
#: Ball radius, as in the XML (m).
BALL_RADIUS = 0.025
#: Action 1.0 moves the end-effector target by this much per step (m), as in Fetch.
ACTION_SCALE = 0.05
N_GOALS = 4
#: The views of ``render()``: ``"top"`` straight down on the goals (looking at their centre, set once the task
#: is built), the robot translucent; ``"behind"`` from behind the robot's table side.
VIEWS = {
    "top": {"distance": 0.8, "azimuth": 180.0, "elevation": -90.0, "lookat": np.array([1.363, 0.749, 0.425])},
    "behind": {"distance": 1.3, "azimuth": 180.0, "elevation": -65.0, "lookat": np.array([1.3, 0.75, 0.4])},
}
#: The robot's colour in the top view: faint, so the ball and goals show through the arm.
TRANSLUCENT_ROBOT_RGBA = (0.6, 0.65, 0.75, 0.1)
#: The fingers and the grip point's marker in the top view: what a person judging "is it pushing?" looks for.
GRIPPER_RGBA = (1.0, 0.55, 0.0, 0.85)
GRIP_MARKER_RGBA = (1.0, 0.85, 0.0, 1.0)
GRIP_MARKER_RADIUS = 0.008
N_FETCH_OBS = 25
#: What the task reports of the ball in each step's ``info``, over the episode so far (see the module docstring).
BALL_INFO_KEYS = ("is_success", "ever_at_goal", "steps_at_goal", "ball_off_table")


@dataclass(frozen=True)
class PushState:
    """
    What a teacher can read of the simulator (world frame, metres and m/s).

    :param gripper_pos: the gripper's grip point, (3,)
    :param gripper_vel: its linear velocity, (3,)
    :param ball_pos: the ball's centre, (3,)
    :param ball_vel: its linear velocity, (3,)
    :param goals: the four goal positions, (4, 3)
    :param contact: whether any part of the gripper touches the ball
    :param goal_index: the goal the ball is at (within the success distance), or ``None``
    :param distance_threshold: the success distance (m)
    """

    gripper_pos: np.ndarray
    gripper_vel: np.ndarray
    ball_pos: np.ndarray
    ball_vel: np.ndarray
    goals: np.ndarray
    contact: bool
    goal_index: int | None
    distance_threshold: float


def _min_goal_distance(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
    """Distance to the nearest goal, for (..., 12) achieved and desired goals (four pairs of 3-D points)."""
    gap = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
    squared = np.square(gap).reshape(*gap.shape[:-1], N_GOALS, 3).sum(axis=-1)
    return np.sqrt(squared.min(axis=-1))


class RobotPushMultiGoalEnv(MujocoFetchEnv, EzPickle):
    """
    Robot Push Multi as a Gymnasium-Robotics ``GoalEnv`` (see the module docstring for the task).

    :param distance_threshold: success distance between the ball's centre and a goal (m)
    :param terminate_at_goal: reading B of the task: the episode terminates on the first step the ball is at a
        goal (see the module docstring); ``False`` (reading A) never terminates early
    :param view: ``"top"`` (straight down, the robot translucent: it never hides the ball or the goals) or
        ``"behind"`` (from behind the robot)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames
    :param height: height of rendered frames
    """

    def __init__(self, distance_threshold: float = 0.05, terminate_at_goal: bool = False, view: str = "top", **kwargs: Any):
        if not distance_threshold > 0:
            raise ValueError(f"distance_threshold must be positive (metres), got {distance_threshold!r}.")
        if not isinstance(terminate_at_goal, (bool, np.bool_)):
            raise ValueError(
                f"terminate_at_goal must be True (reading B: the episode ends at a goal) or False (reading A), "
                f"got {terminate_at_goal!r}."
            )
        if view not in VIEWS:
            raise ValueError(f"view must be one of {sorted(VIEWS)}, got {view!r}.")
        initial_qpos = {
            "robot0:slide0": 0.405,
            "robot0:slide1": 0.48,
            "robot0:slide2": 0.0,
            "object0:joint": [1.25, 0.53, 0.425, 1.0, 0.0, 0.0, 0.0],
        }
        super().__init__(
            model_path=MODEL_XML_PATH,
            has_object=True,
            block_gripper=True,
            n_substeps=20,
            gripper_extra_height=0.0,
            target_in_the_air=False,
            target_offset=0.0,
            obj_range=BALL_RANGE,
            target_range=GOAL_OFFSET,
            distance_threshold=distance_threshold,
            initial_qpos=initial_qpos,
            reward_type="sparse",
            default_camera_config={k: np.copy(v) if isinstance(v, np.ndarray) else v for k, v in VIEWS[view].items()},
            **kwargs,
        )
        EzPickle.__init__(
            self, distance_threshold=distance_threshold, terminate_at_goal=terminate_at_goal, view=view, **kwargs
        )
        self.view = view
        self.terminate_at_goal = bool(terminate_at_goal)
        self._episode = {"ever_at_goal": 0.0, "steps_at_goal": 0.0, "ball_off_table": 0.0}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        centre = self.initial_gripper_xpos[:2]
        corners = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype=np.float64) * GOAL_OFFSET
        self.goal_positions = np.column_stack([centre + corners, np.full(N_GOALS, self.height_offset)])
        self.goal = self.goal_positions.ravel().copy()
        if view == "top":
            self.mujoco_renderer.default_cam_config["lookat"] = self.goal_positions.mean(axis=0)
            for geom in range(self.model.ngeom):
                body = self._mujoco.mj_id2name(self.model, self._mujoco.mjtObj.mjOBJ_BODY, self.model.geom_bodyid[geom])
                if (body or "").startswith("robot0:"):
                    self.model.geom_matid[geom] = -1  # the geom's own colour, not its material's
                    fingers = body in ("robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link")
                    self.model.geom_rgba[geom] = GRIPPER_RGBA if fingers else TRANSLUCENT_ROBOT_RGBA
            grip = self._mujoco.mj_name2id(self.model, self._mujoco.mjtObj.mjOBJ_SITE, "robot0:grip")
            self.model.site_rgba[grip] = GRIP_MARKER_RGBA  # a dot at the grip point, between the fingers
            self.model.site_size[grip] = GRIP_MARKER_RADIUS
        self._gripper_geoms = {
            geom
            for geom in range(self.model.ngeom)
            if self._mujoco.mj_id2name(self.model, self._mujoco.mjtObj.mjOBJ_BODY, self.model.geom_bodyid[geom])
            in ("robot0:gripper_link", "robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link")
        }
        self._ball_geom = self._mujoco.mj_name2id(self.model, self._mujoco.mjtObj.mjOBJ_GEOM, "object0")

    # ---------------------------------------------------------------- GoalEnv

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """0 where the ball is within the success distance of any goal, -1 elsewhere; vectorized over leading axes."""
        return -(_min_goal_distance(achieved_goal, desired_goal) > self.distance_threshold).astype(np.float32)

    def _is_success(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        return (_min_goal_distance(achieved_goal, desired_goal) <= self.distance_threshold).astype(np.float32)

    def _sample_goal(self) -> np.ndarray:
        return self.goal_positions.ravel().copy()

    def generate_mujoco_observations(self) -> tuple[np.ndarray, ...]:
        """
        Fetch's observation parts, computed as Fetch does but reading only the two finger joints (Fetch reads
        every robot joint to keep the last two), which saves about a fifth of a step. Identical values
        (tests/test_envs.py compares them with Fetch's own).
        """
        utils, model, data = self._utils, self.model, self.data
        dt = self.n_substeps * model.opt.timestep
        grip_pos = utils.get_site_xpos(model, data, "robot0:grip")
        grip_velp = utils.get_site_xvelp(model, data, "robot0:grip") * dt
        fingers = ("robot0:r_gripper_finger_joint", "robot0:l_gripper_finger_joint")
        gripper_state = np.array([utils.get_joint_qpos(model, data, name)[0] for name in fingers])
        gripper_vel = np.array([utils.get_joint_qvel(model, data, name)[0] for name in fingers]) * dt
        object_pos = utils.get_site_xpos(model, data, "object0")
        object_rot = rotations.mat2euler(utils.get_site_xmat(model, data, "object0"))
        object_velp = utils.get_site_xvelp(model, data, "object0") * dt - grip_velp
        object_velr = utils.get_site_xvelr(model, data, "object0") * dt
        object_rel_pos = object_pos - grip_pos
        return (
            grip_pos,
            object_pos,
            object_rel_pos,
            gripper_state,
            object_rot,
            object_velp,
            object_velr,
            grip_velp,
            gripper_vel,
        )

    def _get_obs(self) -> dict[str, np.ndarray]:
        obs = super()._get_obs()
        obs["achieved_goal"] = np.tile(obs["achieved_goal"], N_GOALS)
        return obs

    # ---------------------------------------------------------------- dynamics

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"RobotPushMulti takes actions of shape {self.action_space.shape} (x, y displacement), "
                f"got shape {action.shape}."
            )
        if not np.all(np.isfinite(action)):
            raise ValueError(f"RobotPushMulti got a non-finite action {action}: check the policy's outputs.")
        obs, reward, terminated, truncated, info = super().step(action)
        at_goal = bool(info["is_success"])
        episode = self._episode
        episode["steps_at_goal"] += float(at_goal)
        episode["ever_at_goal"] = max(episode["ever_at_goal"], float(at_goal))
        ball_z = self._utils.get_site_xpos(self.model, self.data, "object0")[2]
        episode["ball_off_table"] = max(episode["ball_off_table"], float(ball_z < self.height_offset - BALL_RADIUS))
        info.update(episode)
        if self.terminate_at_goal and at_goal:
            terminated = True
        return obs, float(reward), terminated, truncated, info

    def _set_action(self, action: np.ndarray) -> None:
        # Height held: servo back to the start height; gripper held closed (block_gripper).
        dz = np.clip(
            (self.initial_gripper_xpos[2] - self._utils.get_site_xpos(self.model, self.data, "robot0:grip")[2]) / ACTION_SCALE,
            -1,
            1,
        )
        super()._set_action(np.array([action[0], action[1], dz, 0.0]))

    def _reset_sim(self) -> bool:
        self._episode = dict.fromkeys(self._episode, 0.0)
        super()._reset_sim()  # Fetch's reset (its own object placement is replaced below)
        centre = self.initial_gripper_xpos[:2]
        while True:
            ball_xy = centre + self.np_random.uniform(-BALL_RANGE, BALL_RANGE, size=2)
            if np.linalg.norm(ball_xy - centre) >= BALL_MIN_GRIPPER_DISTANCE:
                break
        qpos = self._utils.get_joint_qpos(self.model, self.data, "object0:joint")
        qpos[:2] = ball_xy
        qpos[2] = self.height_offset
        self._utils.set_joint_qpos(self.model, self.data, "object0:joint", qpos)
        self._mujoco.mj_forward(self.model, self.data)
        return True

    def _render_callback(self) -> None:
        for k, goal in enumerate(self.goal_positions):
            site = self._mujoco.mj_name2id(self.model, self._mujoco.mjtObj.mjOBJ_SITE, f"goal{k}")
            body_pos = self.data.site_xpos[site] - self.model.site_pos[site]
            self.model.site_pos[site] = goal - body_pos - np.array([0.0, 0.0, BALL_RADIUS - 0.001])
        self._mujoco.mj_forward(self.model, self.data)

    # ---------------------------------------------------------------- teachers' interface

    def push_state(self) -> PushState:
        """The simulator state teachers read (see :class:`PushState`)."""
        ball_pos = self._utils.get_site_xpos(self.model, self.data, "object0").copy()
        distances = np.linalg.norm(self.goal_positions - ball_pos, axis=1)
        nearest = int(np.argmin(distances))
        contact = any(
            {int(c.geom1), int(c.geom2)} & self._gripper_geoms and self._ball_geom in (c.geom1, c.geom2)
            for c in self.data.contact[: self.data.ncon]
        )
        return PushState(
            gripper_pos=self._utils.get_site_xpos(self.model, self.data, "robot0:grip").copy(),
            gripper_vel=self._utils.get_site_xvelp(self.model, self.data, "robot0:grip").copy(),
            ball_pos=ball_pos,
            ball_vel=self._utils.get_site_xvelp(self.model, self.data, "object0").copy(),
            goals=self.goal_positions.copy(),
            contact=bool(contact),
            goal_index=nearest if distances[nearest] <= self.distance_threshold else None,
            distance_threshold=float(self.distance_threshold),
        )

    def set_ball_position(self, xy: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """
        Place the ball at ``xy`` on the table (for tests and scripted set-ups).

        :param xy: the ball's (x, y) in the world frame (m)
        :param velocity: its horizontal (x, y) velocity (m/s); at rest if ``None``
        """
        qpos = self._utils.get_joint_qpos(self.model, self.data, "object0:joint")
        qpos[:2], qpos[2], qpos[3:] = np.asarray(xy, dtype=np.float64), self.height_offset, [1.0, 0.0, 0.0, 0.0]
        self._utils.set_joint_qpos(self.model, self.data, "object0:joint", qpos)
        qvel = np.zeros(6)
        if velocity is not None:
            qvel[:2] = velocity
        self._utils.set_joint_qvel(self.model, self.data, "object0:joint", qvel)
        self._mujoco.mj_forward(self.model, self.data)


class RobotPushMultiEnv(gym.Env):
    """
    Robot Push Multi with a flat 37-D ``Box`` observation: the 25-D Fetch observation, then the four goals.

    It runs a :class:`RobotPushMultiGoalEnv` (``self.task``) and flattens its observations. It is a plain
    ``gym.Env`` on purpose, not a wrapper: it has no ``compute_reward``, so SB3 and the zoo do not take it
    for a goal-conditioned env. Takes the keyword arguments of :class:`RobotPushMultiGoalEnv`.
    """

    metadata = RobotPushMultiGoalEnv.metadata

    def __init__(self, **kwargs: Any):
        self.task = RobotPushMultiGoalEnv(**kwargs)
        self.action_space = self.task.action_space
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(N_FETCH_OBS + 3 * N_GOALS,), dtype=np.float64)
        self.render_mode = self.task.render_mode

    @staticmethod
    def flatten(observation: dict[str, np.ndarray]) -> np.ndarray:
        """The flat observation of a goal-variant observation."""
        return np.concatenate([observation["observation"], observation["desired_goal"]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.task.reset(seed=seed, options=options)
        return self.flatten(obs), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.task.step(action)
        return self.flatten(obs), reward, terminated, truncated, info

    def render(self) -> Any:
        return self.task.render()

    def close(self) -> None:
        self.task.close()

    def push_state(self) -> PushState:
        """The simulator state teachers read (see :class:`PushState`)."""
        return self.task.push_state()

    def set_ball_position(self, xy: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Place the ball at ``xy`` on the table, at rest or with a horizontal ``velocity`` (m/s)."""
        self.task.set_ball_position(xy, velocity)

    @property
    def goal_positions(self) -> np.ndarray:
        """The four goals, (4, 3)."""
        return self.task.goal_positions

    @property
    def initial_gripper_xpos(self) -> np.ndarray:
        """Where the gripper starts (the centre of the work area), (3,)."""
        return self.task.initial_gripper_xpos
