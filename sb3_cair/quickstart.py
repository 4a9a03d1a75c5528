"""
Train CAIR on its default task with its default teacher (Robot Push Multi, push teacher) through rl-zoo3 and
the shipped ``hyperparams/cair.yml``, then plot the evaluation curve.

    python -m sb3_cair.quickstart --steps 10000 --out quickstart_output

Writes the zoo's run folder ``<out>/cair/<env>_<n>/`` (the model ``<env>.zip``, ``best_model.zip``,
``evaluations.npz``, the hyperparameters used) and ``<out>/learning_curve.png``.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from sb3_cair import zoo


def plot_evaluations(evaluations_path: str, png_path: str, title: str) -> str:
    """Plot SB3's ``evaluations.npz``: success rate when the task reports it, else the return. Returns a summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(evaluations_path)
    steps = data["timesteps"]
    successes = data["successes"] if "successes" in data and data["successes"].size else None
    values, label = (successes, "success rate") if successes is not None else (data["results"], "episode return")
    mean = values.mean(axis=1)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(steps, mean, marker="o", label=f"CAIR, mean over {values.shape[1]} deterministic evaluation episodes")
    if successes is None:
        std = values.std(axis=1)
        ax.fill_between(steps, mean - std, mean + std, alpha=0.3, label="± std over episodes")
    else:
        ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(label)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
    return f"last evaluation ({int(steps[-1])} steps): {label} {mean[-1]:.2f} over {values.shape[1]} episodes"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="RobotPushMulti-v0", help="an env id with an entry in hyperparams/cair.yml")
    parser.add_argument("--steps", type=int, default=10_000, help="environment steps to train for")
    parser.add_argument("--eval-freq", type=int, default=2_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="quickstart_output")
    args = parser.parse_args(argv)

    zoo.train(
        [
            "--algo",
            "cair",
            "--env",
            args.env,
            "-n",
            str(args.steps),
            "--seed",
            str(args.seed),
            "-f",
            args.out,
            "--eval-freq",
            str(args.eval_freq),
            "--eval-episodes",
            str(args.eval_episodes),
            "--num-threads",
            "1",
        ]
    )
    runs = sorted(
        (d for d in os.listdir(os.path.join(args.out, "cair")) if d.startswith(args.env + "_")),
        key=lambda d: int(d.rsplit("_", 1)[1]),
    )
    run_dir = os.path.join(args.out, "cair", runs[-1])
    png_path = os.path.join(args.out, "learning_curve.png")
    summary = plot_evaluations(os.path.join(run_dir, "evaluations.npz"), png_path, f"CAIR on {args.env} (seed {args.seed})")
    print(summary)
    print(f"model: {os.path.join(run_dir, args.env + '.zip')}\ncurve: {png_path}")


if __name__ == "__main__":
    main()
