"""
Scripted policies on both readings of Robot Push Multi: what happens to the ball, and what each teacher approves.

For each policy and reading (A: ``RobotPushMulti-v0``, judged at the episode's end; B: ``RobotPushMultiReach-v0``,
the episode ends at a goal), over the same seeded episodes: the success rate (the reading's own rule), the share of
episodes whose ball was ever at a goal and that lost the ball off the table, the mean steps at a goal, and the
share of steps each Robot Push Multi teacher (push, P+G, goal-push) approves. These are the random-policy and
expert rows of the reports, and the measurements the goal-push teacher's thresholds were set from (the ball's
speed towards the nearest goal while the expert pushes it, and while nobody touches it).

    python benchmarks/scripted_policies.py --out benchmarks/results/scripted_policies.json

Reset seeds are ``first-seed`` to ``first-seed + episodes - 1`` (default 1000-1039: no training seed).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from _common import code_version, write_result

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair.envs import BALL_INFO_KEYS, RobotPushMultiExpert
from sb3_cair.envs.discrete import DEFAULT_DIRECTIONS, DEFAULT_MAGNITUDES, displacement_table, nearest_entry
from sb3_cair.envs.expert import split_flat_observation
from sb3_cair.teachers import GoalPushTeacher, PushGoalTeacher, PushTeacher
from sb3_cair.teachers.distilled import shipped_oracle

READINGS = {"A": "RobotPushMulti-v0", "B": "RobotPushMultiReach-v0"}
TEACHERS = {"push": PushTeacher, "pg": PushGoalTeacher, "goalpush": GoalPushTeacher}
TABLE = displacement_table(DEFAULT_DIRECTIONS, DEFAULT_MAGNITUDES)  # the discrete ids' actions


class StraightPusher(RobotPushMultiExpert):
    """The expert's approach, then a push at a fixed speed (never slowing) towards ``direction``: the nearest goal
    (``None``) or a direction fixed per episode."""

    def __init__(self, speed: float, random_direction: bool = False, seed: int = 0):
        super().__init__(push_speed=speed)
        self.random_direction = random_direction
        self.rng = np.random.default_rng(seed)
        self.angle = 0.0

    def new_episode(self) -> None:
        self.angle = float(self.rng.uniform(0, 2 * np.pi))

    def _act(self, obs: np.ndarray) -> np.ndarray:
        parts = split_flat_observation(obs)
        grip, ball, goals = parts["gripper_pos"][:2], parts["ball_pos"][:2], parts["goals"][:, :2]
        if self.random_direction:
            u = np.array([np.cos(self.angle), np.sin(self.angle)])
        else:
            goal = goals[np.argmin(np.linalg.norm(goals - ball, axis=1))]
            u = (goal - ball) / max(float(np.linalg.norm(goal - ball)), 1e-9)
        rel = grip - ball
        along, lateral = float(rel @ u), float(rel @ np.array([-u[1], u[0]]))
        if along > -0.8 * self.behind or abs(lateral) > 0.012:
            return super()._act(obs) if not self.random_direction else self._line_up(grip, ball, u, along, lateral)
        action = u * self.push_speed
        return action.astype(np.float32)

    def _line_up(self, grip: np.ndarray, ball: np.ndarray, u: np.ndarray, along: float, lateral: float) -> np.ndarray:
        perp = np.array([-u[1], u[0]])
        side = 1.0 if lateral >= 0 else -1.0
        if along > -0.5 * self.behind and abs(lateral) < self.clearance * 0.8:
            target = ball + side * self.clearance * perp + max(along, 0.0) * u
        else:
            target = ball - self.behind * u
        action = (target - grip) / 0.05
        norm = np.linalg.norm(action)
        return (action / norm if norm > 1 else action).astype(np.float32)


def policies(env: gym.Env, seed: int) -> dict[str, Callable[[Any], np.ndarray]]:
    expert, oracle = RobotPushMultiExpert(), shipped_oracle()
    rng = np.random.default_rng(seed)
    space = env.action_space
    space.seed(seed)
    return {
        "random": lambda obs: space.sample(),
        "expert": expert,
        "expert, action noise 0.3": lambda obs: np.clip(expert(obs) + rng.normal(0, 0.3, 2), -1, 1).astype(np.float32),
        "push at the nearest goal at 0.6, never slowing": StraightPusher(0.6),
        "push in a random direction per episode": StraightPusher(0.6, random_direction=True, seed=seed),
        # the trained-network oracle shipped with the package, as it is and restricted to the discrete ids' table
        "distilled oracle": oracle,
        "distilled oracle, nearest entry of the 17-action table": lambda obs: TABLE[nearest_entry(TABLE, oracle(obs))].astype(
            np.float32
        ),
    }


def run(env_id: str, name: str, episodes: int, first_seed: int) -> tuple[dict[str, Any], dict[str, list[float]]]:
    env = gym.make(env_id)
    teachers = {key: cls(env) for key, cls in TEACHERS.items()}  # judge the same state; none steps the env
    act = policies(env, first_seed)[name]
    final: dict[str, list[float]] = {key: [] for key in BALL_INFO_KEYS}
    approved = {key: [] for key in TEACHERS}
    speeds: dict[str, list[float]] = {"pushing": [], "untouched": []}
    lengths = []
    for seed in range(first_seed, first_seed + episodes):
        obs, _ = env.reset(seed=seed)
        if isinstance(act, StraightPusher):
            act.new_episode()
        done, steps = False, 0
        while not done:
            action = act(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
            for key, teacher in teachers.items():
                approved[key].append(teacher.feedback(None, action, reward, obs, terminated, info) == 1)
            state = env.unwrapped.push_state()
            near = state.contact or np.linalg.norm(state.gripper_pos[:2] - state.ball_pos[:2]) < 0.06
            speeds["pushing" if near else "untouched"].append(teachers["goalpush"].speed_towards_goal())
            done = terminated or truncated
        lengths.append(steps)
        for key in BALL_INFO_KEYS:
            final[key].append(float(info[key]))
    env.close()
    row = {
        "success": float(np.mean(final["is_success"])),
        "ever_at_goal": float(np.mean(final["ever_at_goal"])),
        "ball_off_table": float(np.mean(final["ball_off_table"])),
        "steps_at_goal": float(np.mean(final["steps_at_goal"])),
        "episode_length": float(np.mean(lengths)),
        "approved": {key: float(np.mean(values)) for key, values in approved.items()},
    }
    return row, speeds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--out", default="benchmarks/results/scripted_policies.json")
    args = parser.parse_args()
    started = time.time()
    rows: dict[str, dict[str, Any]] = {reading: {} for reading in READINGS}
    expert_speeds: dict[str, list[float]] = {}
    for reading, env_id in READINGS.items():
        for name in policies(gym.make(env_id), 0):
            rows[reading][name], speeds = run(env_id, name, args.episodes, args.first_seed)
            if reading == "A" and name == "expert":
                expert_speeds = speeds
            print(reading, name, rows[reading][name], flush=True)

    def percentiles(values: list[float]) -> dict[str, float]:
        return {f"p{q}": round(float(np.percentile(values, q)), 4) for q in (5, 10, 25, 50, 75, 90, 95)}

    pushing = np.asarray(expert_speeds["pushing"])
    result = {
        "command": f"python benchmarks/scripted_policies.py --episodes {args.episodes} --first-seed {args.first_seed}",
        "code": code_version(),
        "episodes": args.episodes,
        "seeds": [args.first_seed, args.first_seed + args.episodes - 1],
        "readings": READINGS,
        "rows": rows,
        "goalpush_thresholds": {
            "expert_speed_towards_goal_at_ball": percentiles(expert_speeds["pushing"]),
            "expert_speed_towards_goal_at_ball_moving": percentiles(list(pushing[pushing > 0.01])),
            "ball_speed_towards_goal_untouched": percentiles(expert_speeds["untouched"]),
            "expert_slowest_push_m_per_s": 0.15 * 0.05 / 0.04,
            "full_speed_push_m_per_s": 1.0 * 0.05 / 0.04,
            "chosen": {"min_goal_speed": GoalPushTeacher.__init__.__defaults__[0], "near_distance": 0.06},  # type: ignore[index]
        },
        "seconds": round(time.time() - started, 1),
    }
    write_result(args.out, result, ["goalpush_thresholds"])


if __name__ == "__main__":
    main()
