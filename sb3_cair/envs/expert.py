"""
The scripted expert of Robot Push Multi (:class:`RobotPushMultiExpert`): the oracle of the oracle teachers and the
reference policy of the benchmarks, and :func:`split_flat_observation`, which names the parts of a flat observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_cair.envs.robot_push_multi import ACTION_SCALE, N_FETCH_OBS, N_GOALS


def split_flat_observation(obs: np.ndarray) -> dict[str, np.ndarray]:
    """Name the parts of a flat observation (or a batch of them): gripper, ball, relative position, goals."""
    obs = np.asarray(obs)
    return {
        "gripper_pos": obs[..., 0:3],
        "ball_pos": obs[..., 3:6],
        "ball_rel_pos": obs[..., 6:9],
        "goals": obs[..., N_FETCH_OBS:].reshape(*obs.shape[:-1], N_GOALS, 3),
    }


class RobotPushMultiExpert:
    """
    A scripted controller for ``RobotPushMulti-v0`` (flat observations): it moves behind the ball, on the far
    side from the goal nearest the ball, and pushes it in, slowing down as the ball nears the goal.

    Usable as ``expert(obs) -> action`` and, like an SB3 model, as ``expert.predict(obs, deterministic=True)``;
    both take one observation or a batch.

    :param behind: how far behind the ball's centre the gripper lines up (m)
    :param clearance: lateral distance kept from the ball while going around it (m)
    :param push_speed: action magnitude while pushing far from the goal
    """

    def __init__(self, behind: float = 0.055, clearance: float = 0.09, push_speed: float = 0.6):
        self.behind = behind
        self.clearance = clearance
        self.push_speed = push_speed

    def _act(self, obs: np.ndarray) -> np.ndarray:
        parts = split_flat_observation(obs)
        grip, ball, goals = parts["gripper_pos"][:2], parts["ball_pos"][:2], parts["goals"][:, :2]
        goal = goals[np.argmin(np.linalg.norm(goals - ball, axis=1))]
        to_goal = goal - ball
        distance = np.linalg.norm(to_goal)
        u = to_goal / max(distance, 1e-9)
        perp = np.array([-u[1], u[0]])
        rel = grip - ball
        along, lateral = float(rel @ u), float(rel @ perp)
        side = 1.0 if lateral >= 0 else -1.0
        if along > -0.5 * self.behind and abs(lateral) < self.clearance * 0.8:
            # In front of or beside the ball: step out sideways first, without touching it.
            target = ball + side * self.clearance * perp + max(along, 0.0) * u
            gain = 1.0
        elif along > -0.8 * self.behind or abs(lateral) > 0.012:
            # Line up behind the ball.
            target = ball - self.behind * u
            gain = 1.0
        else:
            # Push through the ball towards the goal, more gently as it gets close.
            target = ball + 0.05 * u
            gain = float(np.clip(self.push_speed * distance / 0.1, 0.15, self.push_speed))
        action = (target - grip) / ACTION_SCALE
        norm = np.linalg.norm(action)
        if norm > gain:
            action *= gain / norm
        return action.astype(np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.ndim == 1:
            return self._act(obs)
        return np.stack([self._act(o) for o in obs])

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """SB3-style: ``(action, None)``; the expert is deterministic."""
        return self(observation), None
