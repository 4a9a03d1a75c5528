"""
Tasks. Importing :mod:`sb3_cair` registers them with Gymnasium (MuJoCo is imported only when one is made).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

ROBOT_PUSH_MULTI_STEPS = 100


#: The registered ids of Robot Push Multi, by reading of the paper's success rule (see
#: :mod:`sb3_cair.envs.robot_push_multi`): A judges success at the episode's end, B ends the episode at a goal.
ROBOT_PUSH_MULTI_IDS = {
    "A": ("RobotPushMulti-v0", "RobotPushMultiGoal-v0", "RobotPushMultiDiscrete-v0"),
    "B": ("RobotPushMultiReach-v0", "RobotPushMultiReachGoal-v0", "RobotPushMultiReachDiscrete-v0"),
}


def register_envs() -> None:
    """Register Robot Push Multi, once: ``RobotPushMulti-v0`` (flat), ``RobotPushMultiGoal-v0`` (GoalEnv) and
    ``RobotPushMultiDiscrete-v0`` (flat, discrete actions) for reading A, and the same three with ``Reach`` in the
    name (``RobotPushMultiReach-v0``, ...) for reading B."""
    entry_points = (
        "sb3_cair.envs.robot_push_multi:RobotPushMultiEnv",
        "sb3_cair.envs.robot_push_multi:RobotPushMultiGoalEnv",
        "sb3_cair.envs.discrete:make_robot_push_multi_discrete",
    )
    for reading, env_ids in ROBOT_PUSH_MULTI_IDS.items():
        for env_id, entry_point in zip(env_ids, entry_points, strict=True):
            if env_id not in gym.registry:
                kwargs = {"terminate_at_goal": True} if reading == "B" else {}
                gym.register(id=env_id, entry_point=entry_point, max_episode_steps=ROBOT_PUSH_MULTI_STEPS, kwargs=kwargs)


def __getattr__(name: str) -> Any:
    # Lazy access to the MuJoCo task classes, so that `import sb3_cair` does not import MuJoCo.
    if name in ("RobotPushMultiEnv", "RobotPushMultiGoalEnv", "PushState", "BALL_INFO_KEYS"):
        from sb3_cair.envs import robot_push_multi

        return getattr(robot_push_multi, name)
    if name in ("RobotPushMultiExpert", "split_flat_observation"):
        from sb3_cair.envs import expert

        return getattr(expert, name)
    if name in ("DiscreteDisplacements", "DiscreteRobotPushMultiExpert", "displacement_table"):
        from sb3_cair.envs import discrete

        return getattr(discrete, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BALL_INFO_KEYS",
    "ROBOT_PUSH_MULTI_IDS",
    "ROBOT_PUSH_MULTI_STEPS",
    "DiscreteDisplacements",
    "DiscreteRobotPushMultiExpert",
    "PushState",
    "RobotPushMultiEnv",
    "RobotPushMultiExpert",
    "RobotPushMultiGoalEnv",
    "displacement_table",
    "register_envs",
    "split_flat_observation",
]
