"""
Robot Push Multi with discrete actions, for learners that need them (DQN, Deep TAMER, DQN-TAMER): a table of
(x, y) displacements, "stay" and ``directions`` evenly spaced directions at each of ``magnitudes``. Same task,
reward and observation as ``RobotPushMulti-v0``; registered as ``RobotPushMultiDiscrete-v0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# 8 directions at two magnitudes, and "stay": 17 actions. Chosen by benchmarks/discrete_expert.py (seeds 0-99):
# the expert restricted to it succeeds in 96% of the episodes (continuous: 100%), the best of the 17-action tables
# measured (8 x [0.25, 1]: 81%, 16 x [1]: 60%) and level with 25- and 33-action ones (95%, 93%); 8 x [1]: 53%.
# On seeds 100-199, which chose nothing: 92% (continuous 99%; the 25- and 33-action tables 94%, 95%).
DEFAULT_DIRECTIONS = 8
DEFAULT_MAGNITUDES = (0.5, 1.0)


def displacement_table(directions: int, magnitudes: Sequence[float], stay: bool = True) -> np.ndarray:
    """The (n, 2) table: "stay" first (when ``stay``), then each magnitude's directions, counter-clockwise from +x."""
    if isinstance(directions, bool) or not isinstance(directions, (int, np.integer)) or directions < 1:
        raise ValueError(f"directions must be a whole number of at least 1, got {directions!r}.")
    magnitudes = [float(m) for m in np.atleast_1d(np.asarray(magnitudes, dtype=float))]
    if not magnitudes or not all(0.0 < m <= 1.0 for m in magnitudes):
        raise ValueError(
            f"magnitudes must be one or more values in (0, 1] (a share of the largest displacement), got {magnitudes}."
        )
    if len(set(magnitudes)) != len(magnitudes):
        raise ValueError(f"magnitudes must differ from one another, got {magnitudes}.")
    angles = 2 * np.pi * np.arange(directions) / directions
    rows = [np.zeros((1, 2))] if stay else []
    rows += [m * np.stack([np.cos(angles), np.sin(angles)], axis=1) for m in sorted(magnitudes)]
    table = np.concatenate(rows).astype(np.float32)
    table[np.abs(table) < 1e-7] = 0.0  # exact zeros on the axes
    return table


class DiscreteDisplacements(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """
    ``Discrete(n)`` actions mapped to the (x, y) displacements of :func:`displacement_table`, in the wrapped env's
    normalized action space ([-1, 1] per axis; a magnitude of 1 is its largest step along an axis).

    Teachers that judge the continuous action (e.g. ``PushGoalTeacher``) go inside this wrapper, so that they see
    what the robot does; teachers that compare discrete actions (``DiscreteOracleTeacher``) go outside it.

    :param env: an env with a ``Box`` action space of shape (2,) in [-1, 1], such as ``RobotPushMulti-v0``
    :param directions: evenly spaced directions per magnitude
    :param magnitudes: displacement lengths, each in (0, 1]
    :param stay: whether action 0 is "no displacement"
    """

    def __init__(
        self,
        env: gym.Env,
        directions: int = DEFAULT_DIRECTIONS,
        magnitudes: Sequence[float] = DEFAULT_MAGNITUDES,
        stay: bool = True,
    ):
        space = env.action_space
        if not isinstance(space, spaces.Box) or space.shape != (2,):
            raise ValueError(
                f"DiscreteDisplacements needs an env with a Box action space of shape (2,) (x, y displacement), got {space}."
            )
        if not (np.all(space.low <= -1.0) and np.all(space.high >= 1.0)):
            raise ValueError(f"DiscreteDisplacements needs actions bounded by [-1, 1] or wider, got {space}.")
        gym.utils.RecordConstructorArgs.__init__(self, directions=directions, magnitudes=tuple(magnitudes), stay=stay)
        gym.ActionWrapper.__init__(self, env)
        self.table = displacement_table(directions, magnitudes, stay)
        self.action_space = spaces.Discrete(len(self.table))

    def action(self, action: Any) -> np.ndarray:
        given = np.asarray(action)
        if given.size != 1 or not np.issubdtype(given.dtype, np.integer):
            raise ValueError(
                f"RobotPushMultiDiscrete takes one whole-number action in [0, {len(self.table)}), got {action!r}."
            )
        index = int(given.reshape(()))
        if not 0 <= index < len(self.table):
            raise ValueError(f"RobotPushMultiDiscrete takes actions in [0, {len(self.table)}), got {index}.")
        return self.table[index].copy()

    def nearest(self, continuous: np.ndarray) -> np.ndarray | int:
        """The index of the table entry closest to a continuous action (or to each of a batch), clipped to [-1, 1]."""
        return nearest_entry(self.table, continuous)


def nearest_entry(table: np.ndarray, continuous: np.ndarray) -> np.ndarray | int:
    """The index of ``table``'s entry closest to a continuous action (or to each of a batch), clipped to [-1, 1]."""
    continuous = np.clip(np.asarray(continuous, dtype=np.float32), -1.0, 1.0)
    distances = np.linalg.norm(continuous[..., None, :] - table, axis=-1)
    index = np.argmin(distances, axis=-1)
    return int(index) if np.ndim(index) == 0 else index


def _find_discretizer(env: gym.Env) -> DiscreteDisplacements:
    current: Any = env
    while current is not None:
        if isinstance(current, DiscreteDisplacements):
            return current
        current = getattr(current, "env", None)
    raise ValueError(f"no DiscreteDisplacements wrapper in {env}: make the env with gym.make('RobotPushMultiDiscrete-v0').")


class DiscreteRobotPushMultiExpert:
    """
    The scripted expert (:class:`~sb3_cair.envs.expert.RobotPushMultiExpert`) restricted to a discrete
    table: in each state, the table entry nearest to the continuous expert's action. Its success rate bounds what
    a learner on that table can be expected to reach (``benchmarks/discrete_expert.py`` measures it).

    :param env: the discrete env (or any wrapper around it), whose table is used
    :param kwargs: the continuous expert's parameters
    """

    def __init__(self, env: gym.Env, **kwargs: Any):
        from sb3_cair.envs.expert import RobotPushMultiExpert

        self.discretizer = _find_discretizer(env)
        self.expert = RobotPushMultiExpert(**kwargs)

    def __call__(self, obs: np.ndarray) -> np.ndarray | int:
        return self.discretizer.nearest(self.expert(obs))

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """SB3-style: ``(action, None)``."""
        return np.asarray(self(observation)), None


def make_robot_push_multi_discrete(
    directions: int = DEFAULT_DIRECTIONS, magnitudes: Sequence[float] = DEFAULT_MAGNITUDES, stay: bool = True, **kwargs: Any
) -> gym.Env:
    """The entry point of ``RobotPushMultiDiscrete-v0``: ``RobotPushMulti-v0`` (``kwargs``) with discrete actions."""
    from sb3_cair.envs.robot_push_multi import RobotPushMultiEnv

    return DiscreteDisplacements(RobotPushMultiEnv(**kwargs), directions, magnitudes, stay)
