"""
The random policy's success on Robot Push Multi, on the reset seeds the benchmarks' seeded evaluations use: for each
seed and evaluation point of a profile's budget, the episodes an evaluation at that point plays (its first reset
seeded with ``restart_seed(seed, step)``, as :class:`~sb3_cair.common.evaluation.InfoEvalCallback` seeds them), acted
by uniformly random actions (a generator of its own per evaluation). The floor a learner's evaluations are read
against, with a Wilson 95% interval.

    python benchmarks/random_floor.py --out benchmarks/results/random_floor.json

Budgets: the long profile's (seeds 0-2, every 5,000 steps to 100,000, 20 episodes: 1,200 episodes a reading) and the
env-learning profile's (seeds 0-2, every 2,500 steps to 50,000, 10 episodes: 600), and a cell's final evaluation
(seeds 0-2, 100 episodes from ``restart_seed(seed, FINAL_EVALUATION_STEP)``: 300), on both readings.
``--schedules final`` measures one and keeps the others' floors in the file; ``--seeds 13 14 15`` measures the
floors of other seeds' evaluations (a confirmation's), kept beside seeds 0-2's under keys that name their seeds. A random
policy chooses nothing, so measuring it on reserved seeds spends none of them.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import gymnasium as gym
import numpy as np
from _common import code_version, cpu_name
from runs import DEFAULT_FLOOR_SEEDS, floor_command, floor_key, level
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair.common.checkpoints import restart_seed
from sb3_cair.common.evaluation import FINAL_EVALUATION_STEP, wilson_interval

SCHEDULES = {
    "long": (range(5_000, 100_001, 5_000), 20),
    "env-learning": (range(2_500, 50_001, 2_500), 10),
    # a cell's final evaluation (benchmarks/final_eval.py, sb3_cair.train --final-eval-episodes): 100 episodes
    "final": (range(FINAL_EVALUATION_STEP, FINAL_EVALUATION_STEP + 1), 100),
}
READINGS = {"A": "RobotPushMulti-v0", "B": "RobotPushMultiReach-v0"}
BALL = ("is_success", "ever_at_goal", "ball_off_table")


def evaluation(env: DummyVecEnv, seed: int, episodes: int) -> dict[str, list[float]]:
    """One evaluation's episodes from ``seed``, random actions; the last info's BALL keys of each."""
    env.seed(seed)
    rng = np.random.default_rng(seed)
    env.reset()
    found: dict[str, list[float]] = {key: [] for key in BALL}
    while len(found["is_success"]) < episodes:
        action = rng.uniform(-1.0, 1.0, size=(1, *env.action_space.shape)).astype(np.float32)
        _, _, dones, infos = env.step(action)
        if dones[0]:
            for key in BALL:
                found[key].append(float(infos[0][key]))
    return found


def floor(env_id: str, seeds: list[int], steps: range, episodes: int) -> dict:
    env = DummyVecEnv([lambda: Monitor(gym.make(env_id), info_keywords=BALL)])
    pooled: dict[str, list[float]] = {key: [] for key in BALL}
    per_evaluation = []
    for seed in seeds:
        for step in steps:
            found = evaluation(env, restart_seed(seed, step), episodes)
            per_evaluation.append(float(np.mean(found["is_success"])))
            for key in BALL:
                pooled[key] += found[key]
    env.close()
    n, hits = len(pooled["is_success"]), int(sum(pooled["is_success"]))
    low, high = wilson_interval(hits, n)
    return {
        "episodes": n,
        "success_rate": hits / n,
        "wilson_95": [round(low, 4), round(high, 4)],
        "ever_at_goal": float(np.mean(pooled["ever_at_goal"])),
        "ball_off_table": float(np.mean(pooled["ball_off_table"])),
        "evaluations": len(per_evaluation),
        "best_evaluation": max(per_evaluation),
        "best_level_of_three": float(level(np.asarray(per_evaluation)).max()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "random_floor.json")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_FLOOR_SEEDS))
    parser.add_argument("--schedules", nargs="+", choices=sorted(SCHEDULES), default=list(SCHEDULES),
                        help="measure only these (the others' floors in --out are kept)")  # fmt: skip
    parser.add_argument("--readings", nargs="+", choices=sorted(READINGS), default=list(READINGS),
                        help="measure only these readings (the others' floors in --out are kept)")  # fmt: skip
    args = parser.parse_args(argv)
    kept = json.loads(args.out.read_text())["floors"] if args.out.exists() else {}
    command = floor_command(args.seeds)
    record: dict = {
        "command": "python benchmarks/random_floor.py [--seeds ...] [--schedules ...] (each floor names its own)",
        "policy": "uniformly random actions in [-1, 1], a generator per evaluation seeded with its reset seed",
        "floors": kept,
    }
    for schedule in args.schedules:
        steps, episodes = SCHEDULES[schedule]
        for reading in args.readings:
            env_id = READINGS[reading]
            result = floor(env_id, args.seeds, steps, episodes)
            record["floors"][floor_key(schedule, reading, args.seeds)] = {
                "env_id": env_id, "seeds": sorted(args.seeds), **result, "command": command, "code": code_version(),
                "machine": f"{cpu_name()}, {platform.platform()}",
            }  # fmt: skip
            low, high = result["wilson_95"]
            print(f"{schedule:13s} reading {reading}: {result['success_rate']:.3f} [{low:.3f}, {high:.3f}] over "
                  f"{result['episodes']} episodes; best evaluation {result['best_evaluation']:.2f}, best level of three "
                  f"{result['best_level_of_three']:.2f}")  # fmt: skip
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
