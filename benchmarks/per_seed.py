"""
Per-seed figures of a profile folder, for every row and whatever seeds it has finished: the numbers the learner
study judges settings by (``summarize.py`` compares rows on the seeds all of them have; this does not wait).

    python benchmarks/per_seed.py benchmarks/results/quick [--rows cair-seeable cair-seeable-qfilter sac] [--split 10000]

Robot Push Multi (both readings): success, mean of all evaluations, and at the end, with what happened to the
ball (ever at a goal, off the table, steps at a goal: means of all evaluations) and the best evaluation.
BipedalWalker-v3: return, mean of the
evaluations from half the budget (15,000 of the quick profile's 30,000 steps). Both: the row's last evaluation
by the time SAC's run with the same seed finished ("at SAC's wall-clock"), next to SAC's final evaluation, and each
cell's wall-clock with the machine's mean load average while it ran (cells from before run.py recorded it: none).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from runs import BALL_KEYS, METRIC, RPM_TASKS, Run, chosen, group, load_runs


def late_mean(run: Run, task: str) -> float:
    if task in RPM_TASKS:
        return float(run.values.mean())
    return float(run.values[run.steps >= run.steps[-1] / 2].mean())


def at_time(run: Run, seconds: float) -> float:
    """The run's metric at its last evaluation by ``seconds`` of training wall-clock (NaN before its first)."""
    done = np.nonzero(run.wall <= seconds)[0]
    return float(run.values[done[-1]]) if len(done) else float("nan")


def split_columns(run: Run, split: int) -> str:
    """The metric's mean to ``split`` steps and after it, and the mean trust after it ("-" where there is none)."""
    before, after = run.steps <= split, run.steps > split
    means = [f"{run.values[part].mean():.2f}" if part.any() else "-" for part in (before, after)]
    trust = f"{run.trust[after].mean():.2f}" if run.trust is not None and after.any() else "-"
    return " | ".join([*means, trust]) + " | "


def table(runs: list[Run], task: str, only: list[str] | None, split: int | None = None) -> list[str]:
    rows = group(runs, task)
    sac = {r.seed: r for r in rows.get("sac", [])}
    rpm = task in RPM_TASKS
    metric = "success, mean of all evaluations" if rpm else "return, mean from half the budget"
    ball = " | ".join(f"{name}, mean" for name in BALL_KEYS.values()) + " | best evaluation | " if rpm else ""
    parts = f"mean to {split:,} steps | mean after | trust after | " if split is not None else ""
    timing = "at SAC's wall-clock (SAC's final) | wall-clock (min; load average) |"
    header = f"| row | seed | {metric} | at the end | {ball}{parts}{timing}"
    lines = [header, "|" + "---|" * (header.count("|") - 1)]
    for name in sorted(rows):
        for run in sorted(rows[name], key=lambda r: r.seed):
            if only and not chosen(run, only):
                continue
            ref = sac.get(run.seed)
            when = "-"
            if ref is not None and name != "sac":
                t_ref = float(np.nanmax(ref.wall))
                when = f"{at_time(run, t_ref):.2f} ({ref.values[-1]:.2f}) at {t_ref / 60:.1f} min"
            extra = ""
            if rpm:
                shown = [f"{run.ball[k].mean():.2f}" if k in run.ball else "-" for k in BALL_KEYS]
                extra = " | ".join(shown) + f" | {run.values.max():.2f} | "
            if split is not None:
                extra += split_columns(run, split)
            lines.append(
                f"| {name} | {run.seed} | {late_mean(run, task):.2f} | {run.values[-1]:.2f} | {extra}{when} | "
                f"{run.wall_total / 60:.1f}{f'; {run.load:.1f}' if run.load is not None else ''} |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path)
    parser.add_argument("--rows", nargs="+", help="only these rows: names as in run.py, or task/name (bw/sac)")
    parser.add_argument("--split", type=int, metavar="STEPS", help="also the means to STEPS and after, and the trust after")
    args = parser.parse_args(argv)
    runs = load_runs(args.results)
    for task in METRIC:
        if any(r.task == task and chosen(r, args.rows) for r in runs):
            print(f"\n{task}\n")
            print("\n".join(table(runs, task, args.rows, args.split)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
