"""
Observation variants of Robot Push Multi, judged by the learnability ladder (what limits the task: see the results
pages). The task's rule, its rewards and the teachers (which read the simulator, not the observation) stay as they are.

- :class:`WithoutBallRotation`: the observation without the ball's rotation and angular velocity. Fetch's 25-D part
  was made for FetchPush's box; for a rolling ball its Euler angles (``mat2euler``) wrap at +-pi and its spin says
  nothing the task needs, so six of the 37 numbers are noise a learner must learn to ignore.
- Normalized observations need no wrapper: SB3's ``VecNormalize``, through the entry's ``normalize: true`` (as
  rl-zoo3's Fetch entries do), or ``-params normalize:True``.

In rl-zoo3 the wrapper goes last in ``env_wrapper``, after the teacher:

    >>> import gymnasium as gym
    >>> import sb3_cair
    >>> from sb3_cair.envs.observations import WithoutBallRotation
    >>> env = WithoutBallRotation(gym.make("RobotPushMultiReach-v0"))
    >>> env.observation_space.shape
    (31,)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: Where the ball's rotation (Euler angles) and angular velocity sit in Fetch's 25-D observation part
BALL_ROTATION = (*range(11, 14), *range(17, 20))
N_FETCH_OBS = 25


class WithoutBallRotation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """
    Robot Push Multi's observation without the ball's rotation and angular velocity (:data:`BALL_ROTATION`): 31-D
    for the flat variants, a 19-D ``observation`` for the goal variant (its goals as they are).

    :param env: a Robot Push Multi env (flat ``Box`` of 37, or the goal variant's ``Dict``)
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        inner = space["observation"] if isinstance(space, spaces.Dict) else space
        if not isinstance(inner, spaces.Box) or inner.shape is None or len(inner.shape) != 1 or inner.shape[0] < N_FETCH_OBS:
            raise ValueError(
                f"WithoutBallRotation needs Robot Push Multi's observation (a flat Box of at least {N_FETCH_OBS}, or a Dict "
                f"with one as 'observation'), got {space}."
            )
        self._keep = np.array([i for i in range(inner.shape[0]) if i not in BALL_ROTATION])
        kept = spaces.Box(inner.low[self._keep], inner.high[self._keep], dtype=inner.dtype)  # type: ignore[arg-type]
        self.observation_space = spaces.Dict({**space.spaces, "observation": kept}) if isinstance(space, spaces.Dict) else kept

    def observation(self, observation: Any) -> Any:
        if isinstance(observation, dict):
            return {**observation, "observation": observation["observation"][self._keep]}
        return observation[self._keep]
