"""
Robot Push Multi: raw simulation speed against Gymnasium-Robotics' FetchPush-v4 (same run, interleaved),
and the success rates of the scripted expert and of a random policy.

    python benchmarks/env_speed.py --repeats 5 --steps 5000 --episodes 100 --out benchmarks/results/env_speed.json

Speed: env steps per second with uniform random actions, one process, median over repeats. Success: the
fraction of seeded episodes (seeds 0..episodes-1) whose last step has ``is_success`` (the Fetch convention).
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np
from _common import write_result

import sb3_cair
from sb3_cair.envs.expert import RobotPushMultiExpert

gym.register_envs(gymnasium_robotics)


def steps_per_second(env_id: str, steps: int, seed: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def success_rate(policy, episodes: int) -> tuple[float, list[int]]:
    env = gym.make("RobotPushMulti-v0")
    env.action_space.seed(0)
    successes = []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs, env))
            done = terminated or truncated
        successes.append(int(info["is_success"]))
    return float(np.mean(successes)), successes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", default="benchmarks/results/env_speed.json")
    args = parser.parse_args()

    speeds: dict[str, list[float]] = {"RobotPushMulti-v0": [], "FetchPush-v4": []}
    for repeat in range(args.repeats):  # interleaved, so both see the same machine load
        for env_id in speeds:
            speeds[env_id].append(steps_per_second(env_id, args.steps, seed=repeat))
    expert = RobotPushMultiExpert()
    expert_rate, expert_runs = success_rate(lambda obs, env: expert(obs), args.episodes)
    random_rate, _ = success_rate(lambda obs, env: env.action_space.sample(), args.episodes)
    result = {
        "command": "python benchmarks/env_speed.py " + " ".join(f"--{k} {v}" for k, v in vars(args).items()),
        "steps_per_second_median": {k: float(np.median(v)) for k, v in speeds.items()},
        "steps_per_second_all": speeds,
        "ratio_rpm_over_fetchpush": float(np.median(speeds["RobotPushMulti-v0"]) / np.median(speeds["FetchPush-v4"])),
        "expert_success_rate": expert_rate,
        "expert_failures_seeds": [s for s, ok in enumerate(expert_runs) if not ok],
        "random_success_rate": random_rate,
        "episodes": args.episodes,
        "versions": {
            "sb3_cair": sb3_cair.__version__,
            "mujoco": mujoco.__version__,
            "gymnasium": gym.__version__,
            "gymnasium_robotics": gymnasium_robotics.__version__,
            "python": platform.python_version(),
        },
    }
    write_result(
        args.out, result, ["steps_per_second_median", "ratio_rpm_over_fetchpush", "expert_success_rate", "random_success_rate"]
    )


if __name__ == "__main__":
    main()
