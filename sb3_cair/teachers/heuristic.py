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
        super().__init__(env, key=key)
        gym.utils.RecordConstructorArgs.__init__(self, upright_cos=upright_cos, damping=damping, key=key)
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
