"""
What a second torch thread buys on a 2-core machine: CAIR (seeable teacher) and SB3's SAC on BipedalWalker-v3 with
the shipped entries' learner settings (hyperparams/cair.yml and sac.yml's BipedalWalker-v3 networks, batch, learning
rate and update schedule: 64 gradient steps every 64 env steps), timed with 1 and then 2 torch threads, after
``learning_starts``. Run it on an idle machine: the point is whether a cell run alone with both cores ends within a
sitting that a cell run beside another job (one thread each) would not.

    python benchmarks/threads.py --steps 1280 cair sac

Prints env steps per second per algorithm and thread count, and a JSON line of the same.
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1280, help="timed env steps per algorithm and thread count")
    parser.add_argument("algos", nargs="+", choices=["cair", "sac"])
    args = parser.parse_args()

    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC

    from sb3_cair import CAIR
    from sb3_cair.teachers import SeeableTeacher

    settings = dict(learning_rate=7.3e-4, buffer_size=300000, batch_size=256, ent_coef="auto", gamma=0.98, tau=0.02,
                    train_freq=64, gradient_steps=64, learning_starts=256, policy_kwargs=dict(net_arch=[400, 300]),
                    seed=0)  # fmt: skip
    result = {}
    for algo in args.algos:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            env = SeeableTeacher(gym.make("BipedalWalker-v3"))
            if algo == "cair":
                model = CAIR("MlpPolicy", env, kappa=0.9, teach_learning_rate=1e-3, teach_ent_coef=0.1, **settings)
            else:
                model = SAC("MlpPolicy", env, **settings)
            model.learn(256 + 64 * 4)  # past learning_starts and a few rounds of updates
            start = time.perf_counter()
            model.learn(args.steps, reset_num_timesteps=False)
            result[f"{algo}_{threads}"] = args.steps / (time.perf_counter() - start)
            print(algo, threads, "threads:", round(result[f"{algo}_{threads}"], 1), "steps/s", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
