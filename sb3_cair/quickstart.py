"""
Train CAIR (with the task's default teacher) and SAC side by side through rl-zoo3 and the shipped
hyperparameters, then plot both evaluation curves in one figure.

    python -m sb3_cair.quickstart                                   # Pendulum-v1, 6,000 steps each
    python -m sb3_cair.quickstart --env RobotPushMulti-v0 --steps 20000

For every algorithm the zoo's run folder is ``<out>/<algo>/<env>_<n>/`` (the model ``<env>.zip``,
``best_model.zip``, ``evaluations.npz``, the hyperparameters used); the figure is ``<out>/learning_curve.png``.
Both algorithms get the same seed, steps and evaluation schedule; CAIR's settings are ``hyperparams/cair.yml``,
SAC's the shipped ``sac.yml`` where it has the task, else the zoo's own tuned entry.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sb3_cair import zoo

LABELS = {"cair": "CAIR (with its teacher)", "sac": "SAC", "td3": "TD3"}


def read_evaluations(path: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(steps, values per evaluation and episode, label): the success rate when the task reports it, else the return."""
    data = np.load(path)
    successes = data["successes"] if "successes" in data and data["successes"].size else None
    if successes is not None:
        return data["timesteps"], successes, "success rate"
    return data["timesteps"], data["results"], "episode return"


def plot_evaluations(runs: dict[str, str], png_path: str, title: str) -> list[str]:
    """Plot SB3's ``evaluations.npz`` of each run (label -> path) in one figure; a summary line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    summary, label = [], ""
    for name, path in runs.items():
        steps, values, label = read_evaluations(path)
        mean = values.mean(axis=1)
        line = ax.plot(steps, mean, marker="o", label=name)[0]
        if label == "episode return":
            std = values.std(axis=1)
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2, color=line.get_color())
        summary.append(
            f"{name}: {label} {mean[-1]:.2f} at the last evaluation ({int(steps[-1])} steps), "
            f"{mean.mean():.2f} over all {len(steps)} evaluations ({values.shape[1]} episodes each)"
        )
    if label == "success rate":
        ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(label + (" (± std over episodes)" if label == "episode return" else ""))
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
    return summary


def latest_run(out: str, algo: str, env_id: str) -> str:
    folder = os.path.join(out, algo)
    runs = sorted((d for d in os.listdir(folder) if d.startswith(env_id + "_")), key=lambda d: int(d.rsplit("_", 1)[1]))
    return os.path.join(folder, runs[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Pendulum-v1", help="an env id with an entry in hyperparams/cair.yml")
    parser.add_argument("--steps", type=int, default=6_000, help="environment steps to train each algorithm for")
    parser.add_argument("--eval-freq", type=int, default=500)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--algos", nargs="+", default=["cair", "sac"], choices=sorted(LABELS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="quickstart_output")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (e.g. in logs)")
    args = parser.parse_args(argv)

    runs, seconds = {}, {}
    for algo in args.algos:
        print(f"training {LABELS[algo]} on {args.env} for {args.steps:,} steps (seed {args.seed})", flush=True)
        started = time.time()
        zoo.train(
            ["--algo", algo, "--env", args.env, "-n", str(args.steps), "--seed", str(args.seed), "-f", args.out,
             "--eval-freq", str(args.eval_freq), "--eval-episodes", str(args.eval_episodes), "--n-eval-envs", "1",
             "--num-threads", "1", "--verbose", "0", *([] if args.no_progress else ["--progress"])]
        )  # fmt: skip
        seconds[algo] = time.time() - started
        runs[algo] = latest_run(args.out, algo, args.env)
    png_path = os.path.join(args.out, "learning_curve.png")
    curves = {f"{LABELS[a]}, {seconds[a] / 60:.1f} min": os.path.join(runs[a], "evaluations.npz") for a in args.algos}
    title = f"{args.env}, seed {args.seed}: deterministic evaluations every {args.eval_freq:,} steps"
    for line in plot_evaluations(curves, png_path, title):
        print(line)
    for algo in args.algos:
        print(f"{LABELS[algo]} model: {os.path.join(runs[algo], args.env + '.zip')}")
    print(f"curves: {png_path}")


if __name__ == "__main__":
    main()
