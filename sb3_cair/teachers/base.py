"""
The teacher base: a Gymnasium wrapper that writes one feedback value per step into ``info``.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym

from sb3_cair.common.feedback import FEEDBACK_KEY, validate_feedback

FeedbackFn = Callable[[Any, Any, SupportsFloat, Any, bool, dict[str, Any]], int]


class Teacher(gym.Wrapper, gym.utils.RecordConstructorArgs, abc.ABC):
    """
    Base class of teachers. After each step it calls :meth:`feedback` on the transition and writes the
    result, -1 (bad), +1 (good) or 0 (silent), into ``info[key]``. Observation, reward and termination pass
    through untouched.

    A new teacher is a subclass that implements :meth:`feedback`, or a plain function given to
    :class:`CallableTeacher`. A subclass with parameters of its own records them first, so that
    ``gym.make(env.spec)`` rebuilds it: ``gym.utils.RecordConstructorArgs.__init__(self, **its_kwargs)``, then
    ``super().__init__(env, key=key)``.

    >>> import gymnasium as gym
    >>> from sb3_cair.teachers import CallableTeacher
    >>> env = CallableTeacher(gym.make("Pendulum-v1"), lambda obs, action, reward, next_obs, terminated, info: 1)
    >>> _ = env.reset(seed=0)
    >>> _, _, _, _, info = env.step(env.action_space.sample())
    >>> info["feedback"]
    1

    :param env: the environment to teach on
    :param key: the ``info`` key to write (``"feedback"``, which CAIR reads by default)
    """

    def __init__(self, env: gym.Env, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, key=key)
        gym.Wrapper.__init__(self, env)
        self.key = key
        self._last_obs: Any = None

    @abc.abstractmethod
    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        """
        The teacher's judgement of one transition.

        :param obs: the observation the action was taken in
        :param action: the action taken
        :param reward: the environment's reward for it
        :param next_obs: the observation after the step
        :param terminated: whether the episode ended in a terminal state
        :param info: the step's info (before the feedback is written)
        :return: -1, 0 (silent) or +1
        """

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        assert self.key not in info, f"info already has a {self.key!r} key: two teachers write the same key"
        value = self.feedback(self._last_obs, action, reward, obs, terminated, info)
        info[self.key] = validate_feedback(value, self.key, f" (from {type(self).__name__})")
        self._last_obs = obs
        return obs, reward, terminated, truncated, info


class CallableTeacher(Teacher):
    """
    A teacher from a plain function ``fn(obs, action, reward, next_obs, terminated, info) -> -1 | 0 | +1``.

    :param env: the environment to teach on
    :param fn: the teacher's rule
    :param key: the ``info`` key to write
    """

    def __init__(self, env: gym.Env, fn: FeedbackFn, key: str = FEEDBACK_KEY):
        if not callable(fn):
            raise TypeError(f"fn must be callable as fn(obs, action, reward, next_obs, terminated, info), got {fn!r}.")
        gym.utils.RecordConstructorArgs.__init__(self, fn=fn, key=key)
        super().__init__(env, key=key)
        self.fn = fn

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        return self.fn(obs, action, reward, next_obs, terminated, info)
