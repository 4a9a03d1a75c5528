"""Shared test helpers: a small synthetic teacher on Pendulum-v1 (the real teachers live in sb3_cair.teachers)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before MuJoCo is imported

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_cair.teachers.base import Teacher

# Small and fast everywhere in the suite.
SMALL = dict(net_arch=[64, 64])


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    th.set_num_threads(1)


class SyntheticTeacher(Teacher):
    """
    +1 when the torque pushes in the direction the pendulum already swings, -1 otherwise; silent on every
    ``silent_every``-th step of an episode. Keeps a log of what it said, for the tests to compare with.
    """

    def __init__(self, env: gym.Env, silent_every: int = 3, key: str = "feedback"):
        super().__init__(env, key=key)
        self.silent_every = silent_every
        self.t = 0
        self.said: list[int] = []

    def reset(self, **kwargs: Any):
        self.t = 0
        return super().reset(**kwargs)

    def feedback(self, obs, action, reward, next_obs, terminated, info) -> int:
        self.t += 1
        value = 0 if self.silent_every and self.t % self.silent_every == 0 else (1 if action[0] * next_obs[2] > 0 else -1)
        self.said.append(value)
        return value


def taught_pendulum(silent_every: int = 3, **kwargs: Any) -> SyntheticTeacher:
    return SyntheticTeacher(gym.make("Pendulum-v1"), silent_every=silent_every, **kwargs)


class InfoEnv(gym.Env):
    """A tiny Box env whose step info is whatever the test asks for (to feed CAIR bad feedback)."""

    def __init__(self, info_fn=lambda t: {"feedback": 1}, action_space: gym.Space | None = None):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = action_space or gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.info_fn = info_fn
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        self.t += 1
        obs = np.full(3, (self.t % 10) / 10.0, dtype=np.float32)
        return obs, 0.0, False, self.t % 20 == 0, self.info_fn(self.t)
