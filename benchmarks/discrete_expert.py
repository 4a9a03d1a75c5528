"""
How much a discrete action table costs on Robot Push Multi: the success rate of the scripted expert restricted to
each table (the nearest table entry to its continuous action, ``DiscreteRobotPushMultiExpert``), beside the
continuous expert, on the same episodes (reset seeds first-seed, first-seed + 1, ...). The best a discrete
learner on a table can be expected to reach is about its restricted expert's rate; the package's default table
was chosen here.

    python benchmarks/discrete_expert.py --episodes 100 --out benchmarks/results/discrete_expert.json
    python benchmarks/discrete_expert.py --first-seed 100 --out benchmarks/results/discrete_expert_confirm.json

The default was chosen on seeds 0-99; seeds 100-199 confirm it.

With ``--random``, a uniformly random policy instead, on the continuous task and on the default table (what "near
random" means for a learner's success rate), on the same episodes, on both readings (reading B ends an episode at a
goal):

    python benchmarks/discrete_expert.py --random --out benchmarks/results/random_policy.json
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from _common import write_result

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair.envs import DiscreteRobotPushMultiExpert, RobotPushMultiExpert
from sb3_cair.envs.discrete import DEFAULT_DIRECTIONS, DEFAULT_MAGNITUDES

TABLES = [  # (directions, magnitudes)
    (4, (1.0,)),
    (8, (1.0,)),
    (8, (0.25, 1.0)),
    (8, (0.5, 1.0)),
    (8, (0.15, 0.5, 1.0)),
    (16, (1.0,)),
    (16, (0.25, 1.0)),
]


def success(env: gym.Env, policy, episodes: int, first_seed: int) -> dict:
    outcomes, steps_to_success, started = [], [], time.time()
    for seed in range(first_seed, first_seed + episodes):
        obs, _ = env.reset(seed=seed)
        done, step, reached = False, 0, None
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            step += 1
            if reached is None and info["is_success"]:
                reached = step
            done = terminated or truncated
        outcomes.append(bool(info["is_success"]))
        if reached is not None:
            steps_to_success.append(reached)
    return {
        "success_rate": float(np.mean(outcomes)),
        "failed_seeds": [first_seed + s for s, ok in enumerate(outcomes) if not ok],
        "median_steps_to_first_success": float(np.median(steps_to_success)) if steps_to_success else None,
        "seconds": round(time.time() - started, 1),
    }


def random_policy(args: argparse.Namespace) -> None:
    rows = {}
    for name, env in [
        ("continuous", gym.make("RobotPushMulti-v0")),
        ("default table", gym.make("RobotPushMultiDiscrete-v0")),
        ("continuous, reading B", gym.make("RobotPushMultiReach-v0")),
        ("default table, reading B", gym.make("RobotPushMultiReachDiscrete-v0")),
    ]:
        env.action_space.seed(args.first_seed)
        rows[name] = success(env, lambda obs, env=env: env.action_space.sample(), args.episodes, args.first_seed)
        print(name, rows[name]["success_rate"], flush=True)
    report(args, rows, policy="uniformly random actions (the action space's own sampler, seeded with the first seed)")


def report(args: argparse.Namespace, rows: dict, **extra: object) -> None:
    """Write the rows' success rates with the command, episodes and seeds."""
    flag = " --random" if args.random else ""
    result = {
        "command": f"python benchmarks/discrete_expert.py{flag} --episodes {args.episodes} --first-seed {args.first_seed} "
        f"--out {args.out}",
        "episodes": args.episodes,
        "seeds": [args.first_seed, args.first_seed + args.episodes - 1],
        **extra,
        "success_rate": {name: row["success_rate"] for name, row in rows.items()},
        "rows": rows,
    }
    write_result(args.out, result, ["success_rate"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--out", default="benchmarks/results/discrete_expert.json")
    parser.add_argument("--random", action="store_true", help="a uniformly random policy instead of the expert")
    args = parser.parse_args()
    if args.random:
        random_policy(args)
        return

    rows = {"continuous": success(gym.make("RobotPushMulti-v0"), RobotPushMultiExpert(), args.episodes, args.first_seed)}
    for directions, magnitudes in TABLES:
        env = gym.make("RobotPushMultiDiscrete-v0", directions=directions, magnitudes=magnitudes)
        name = f"{directions} directions x {list(magnitudes)} + stay ({env.action_space.n} actions)"
        rows[name] = success(env, DiscreteRobotPushMultiExpert(env), args.episodes, args.first_seed)
        print(name, rows[name]["success_rate"], flush=True)
    report(args, rows, default_table={"directions": DEFAULT_DIRECTIONS, "magnitudes": list(DEFAULT_MAGNITUDES)})


if __name__ == "__main__":
    main()
