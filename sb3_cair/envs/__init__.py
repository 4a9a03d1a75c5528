"""
Tasks. Importing :mod:`sb3_cair` registers them with Gymnasium (MuJoCo is imported only when one is made).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

ROBOT_PUSH_MULTI_STEPS = 100


def register_envs() -> None:
    """Register ``RobotPushMulti-v0`` (flat), ``RobotPushMultiGoal-v0`` (GoalEnv) and ``RobotPushMultiDiscrete-v0``
    (flat, discrete actions), once."""
    for env_id, entry_point in [
        ("RobotPushMulti-v0", "sb3_cair.envs.robot_push_multi:RobotPushMultiEnv"),
        ("RobotPushMultiGoal-v0", "sb3_cair.envs.robot_push_multi:RobotPushMultiGoalEnv"),
        ("RobotPushMultiDiscrete-v0", "sb3_cair.envs.discrete:make_robot_push_multi_discrete"),
    ]:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=ROBOT_PUSH_MULTI_STEPS)


def __getattr__(name: str) -> Any:
    # Lazy access to the MuJoCo task classes, so that `import sb3_cair` does not import MuJoCo.
    if name in ("RobotPushMultiEnv", "RobotPushMultiGoalEnv", "RobotPushMultiExpert", "PushState"):
        from sb3_cair.envs import robot_push_multi

        return getattr(robot_push_multi, name)
    if name in ("DiscreteDisplacements", "DiscreteRobotPushMultiExpert", "displacement_table"):
        from sb3_cair.envs import discrete

        return getattr(discrete, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ROBOT_PUSH_MULTI_STEPS",
    "DiscreteDisplacements",
    "DiscreteRobotPushMultiExpert",
    "PushState",
    "RobotPushMultiEnv",
    "RobotPushMultiExpert",
    "RobotPushMultiGoalEnv",
    "displacement_table",
    "register_envs",
]
