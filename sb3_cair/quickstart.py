"""
Train CAIR on its default task with its default teacher, save the model and plot the learning curve.

    python -m sb3_cair.quickstart --steps 6000 --out quickstart_output

Writes ``<out>/cair_model.zip``, ``<out>/evaluations.npz`` (SB3's EvalCallback) and ``<out>/learning_curve.png``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor

from sb3_cair import CAIR
from sb3_cair.teachers import PendulumTeacher

# Default task and teacher. (Robot Push Multi with the push teacher takes over once that task is available.)
TASKS: dict[str, Callable[[], gym.Env]] = {
    "Pendulum-v1": lambda: PendulumTeacher(Monitor(gym.make("Pendulum-v1"))),
}


def plot_curve(evaluations_path: str, png_path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(evaluations_path)
    steps, results = data["timesteps"], data["results"]
    mean, std = results.mean(axis=1), results.std(axis=1)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(steps, mean, label="CAIR (deterministic evaluation)")
    ax.fill_between(steps, mean - std, mean + std, alpha=0.3, label="± std over evaluation episodes")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Pendulum-v1", choices=sorted(TASKS))
    parser.add_argument("--steps", type=int, default=6000, help="environment steps to train for")
    parser.add_argument("--eval-freq", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="quickstart_output")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is as fast as 2 for these networks)")
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    os.makedirs(args.out, exist_ok=True)

    env, eval_env = TASKS[args.env](), TASKS[args.env]()
    model = CAIR("MlpPolicy", env, kappa=0.9, learning_starts=200, seed=args.seed, verbose=0)
    eval_callback = EvalCallback(eval_env, eval_freq=args.eval_freq, n_eval_episodes=5, log_path=args.out, verbose=0)
    model.learn(args.steps, callback=eval_callback, progress_bar=True)

    model_path = os.path.join(args.out, "cair_model")
    model.save(model_path)
    png_path = os.path.join(args.out, "learning_curve.png")
    plot_curve(os.path.join(args.out, "evaluations.npz"), png_path, f"CAIR on {args.env} ({type(env).__name__})")
    final = np.load(os.path.join(args.out, "evaluations.npz"))["results"][-1]
    print(f"final evaluation return: {final.mean():.1f} ± {final.std():.1f} over {len(final)} episodes")
    print(f"model: {model_path}.zip\ncurve: {png_path}")


if __name__ == "__main__":
    main()
