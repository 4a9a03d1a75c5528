"""
Turn a results folder written by ``benchmarks/run.py`` into a report: learning curves per task against env
steps and against wall-clock (mean over seeds with 95% stratified-bootstrap confidence bands, rliable), tables
(RPM: env steps and wall-clock to 50% success as the mean of three consecutive evaluations, which one lucky
evaluation cannot reach; success at checkpoints; BW: return at checkpoints), and the
command, seeds, versions, CPU and thread settings, and what the cells cost (minutes per cell, CPU-hours).

    python benchmarks/summarize.py benchmarks/results/quick            # writes report.md and PNGs there

Success rate (RPM) is the fraction of the evaluation episodes whose last step has ``is_success``; return (BW)
is the mean evaluation return; evaluations are deterministic (the zoo's EvalCallback). The wall-clock of an
evaluation point is the training Monitor's elapsed time when the run had taken that many steps (it includes
the evaluations themselves, for every algorithm alike). "At SAC's wall-clock" compares every row at the time the
fastest SAC seed had finished its budget, each run by its last evaluation by then.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import textwrap
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from _common import code_version, cpu_name
from runs import (
    BALL_KEYS,
    METRIC,
    RPM_TASKS,
    TASK_NAMES,
    Run,
    aligned,
    chosen,
    group,
    held_values,
    level_reached_at,
    load_runs,
    random_floor,
    seeds_of,
    wall_at,
)

SCRIPTED = Path(__file__).resolve().parent / "results" / "scripted_policies.json"


def seeded_estimates(scores: dict[str, Any], func: Any, reps: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """rliable's ``get_interval_estimates``, each key's bootstrap drawn from seed 0: a regenerated report gives the
    same intervals, whichever rows sit beside. (rliable's stratified bootstrap draws from NumPy's global generator
    whatever ``random_state`` says; that generator's state is put back afterwards.)"""
    from rliable import library as rly

    point: dict[str, Any] = {}
    interval: dict[str, Any] = {}
    state = np.random.get_state()
    try:
        for key, score in scores.items():
            np.random.seed(0)
            one = rly.get_interval_estimates({key: score}, func, reps=reps)
            point[key], interval[key] = one[0][key], one[1][key]
    finally:
        np.random.set_state(state)
    return point, interval


def bootstrap_curve(matrix: np.ndarray, reps: int = 5000) -> tuple[np.ndarray, np.ndarray]:
    """Mean over runs (rows) at each point (columns), and its 95% stratified-bootstrap interval (rliable)."""

    def mean_at_points(scores: np.ndarray) -> np.ndarray:  # rliable's aggregate_mean at every point at once
        return np.mean(np.mean(scores, axis=0), axis=0)

    point, interval = seeded_estimates({"x": matrix[:, None, :]}, mean_at_points, reps)
    return point["x"], interval["x"]


def plot_task(task: str, rows: dict[str, list[Run]], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label = METRIC[task][0]
    files = []
    for axis in ("steps", "wall-clock"):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for name, runs in sorted(rows.items()):
            steps, matrix = aligned(runs)
            if axis == "steps":
                x = steps
            else:  # a common time grid, up to the shortest run; each run holds its last evaluation
                end = min(np.nanmax(r.wall[: len(steps)]) for r in runs)
                x = np.linspace(0, end, 60)
                matrix = np.stack([held_values(r, len(steps), x) for r in runs])
                keep = ~np.isnan(matrix).any(axis=0)
                x, matrix = x[keep], matrix[:, keep]
            mean, interval = bootstrap_curve(matrix)
            line = ax.plot(x / (60 if axis != "steps" else 1), mean, label=f"{name} (n={len(runs)})")[0]
            ax.fill_between(x / (60 if axis != "steps" else 1), interval[0], interval[1], alpha=0.2, color=line.get_color())
        floor = random_floor(task, "long", seeds_of(rows))  # these seeds' resets
        if floor is not None:
            ax.axhline(floor[0], color="grey", lw=1, ls=":", label=f"random policy ({floor[1]:,} episodes)")
        ax.set_xlabel("environment steps" if axis == "steps" else "wall-clock (minutes, one core each)")
        ax.set_ylabel(f"{label} (mean, 95% bootstrap CI)")
        ax.set_title(textwrap.fill(TASK_NAMES[task], 80), fontsize=9)  # (the long names fit the figure)
        ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"{task}_{'steps' if axis == 'steps' else 'wallclock'}.png"
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        files.append(name)
    return files


def _ci(values: np.ndarray) -> str:
    """Mean and 95% bootstrap interval over runs (just the value for a single run)."""
    if len(values) == 1:
        return f"{values[0]:.2f}"
    mean, interval = bootstrap_curve(np.asarray(values, dtype=float)[:, None])
    return f"{mean[0]:.2f} [{interval[0][0]:.2f}, {interval[1][0]:.2f}]"


def reference_time(rows: dict[str, list[Run]], reference: str = "sac") -> float | None:
    """
    The wall-clock (s) of the reference row's (SB3's SAC, which CAIR extends) earliest final evaluation over its
    seeds: every row is compared at the time SAC had finished its budget, each run by its last evaluation then.
    """
    if reference not in rows:
        return None
    n = len(aligned(rows[reference])[0])
    return float(min(np.nanmax(r.wall[:n]) for r in rows[reference]))


def _at_time(runs: list[Run], seconds: float) -> str:
    """Each run's last evaluation by ``seconds`` of training wall-clock; mean and CI over runs."""
    n = len(aligned(runs)[0])
    values = np.array([held_values(r, n, np.array([seconds]))[0] for r in runs])
    return "-" if np.isnan(values).any() else _ci(values)


def with_reference_column(table: list[str], rows: dict[str, list[Run]], metric: str) -> list[str]:
    """A task table (header, rule, one line per row in sorted order) with every row at SAC's wall-clock added."""
    t_ref = reference_time(rows)
    if t_ref is None:
        return table
    cells = [f" {metric} at SAC's wall-clock ({t_ref / 60:.1f} min) |", "---|"]
    cells += [f" {_at_time(runs, t_ref)} |" for _, runs in sorted(rows.items())]
    return [line + cell for line, cell in zip(table, cells, strict=True)]


def table_rpm(rows: dict[str, list[Run]]) -> list[str]:
    lines = [
        "| row | seeds | steps to 50% success, mean of 3 evaluations in a row (per seed) | wall-clock to it (min, per seed) "
        "| success at 1/2 budget | success at end | success, mean of all evaluations "
        "| return at end (-100: never at a goal) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in sorted(rows.items()):
        steps, matrix = aligned(runs)
        reached, minutes = [], []
        for run in runs:  # a level one lucky evaluation cannot make (issue 50): the first 3 in a row averaging 0.5
            at = level_reached_at(run.values[: len(steps)], 0.5)  # the last of the three
            reached.append(f"{int(run.steps[at]):,}" if at is not None else f">{int(steps[-1]):,}")
            minutes.append(f"{wall_at(run, at) / 60:.1f}" if at is not None else "-")
        half = int(np.argmin(np.abs(steps - steps[-1] / 2)))
        lines.append(
            f"| {name} | {len(runs)} | {', '.join(reached)} | {', '.join(minutes)} | "
            f"{_ci(matrix[:, half])} ({int(steps[half]):,}) | {_ci(matrix[:, -1])} ({int(steps[-1]):,}) | "
            f"{_ci(matrix.mean(axis=1))} | {_ci(np.array([r.returns[len(steps) - 1] for r in runs]))} |"
        )
    return lines


def table_ball(task: str, rows: dict[str, list[Run]]) -> list[str]:
    """
    What happened to the ball, per row: success beside the share of evaluation episodes whose ball was ever at a goal
    and that lost it off the table, and the steps it spent at a goal; mean of all evaluations (95% CI over seeds),
    and at the end. Rows whose cells ran before evaluations recorded the ball show "-". Below them, the scripted
    policies on the same reading (``benchmarks/scripted_policies.py``): a random policy and the expert.
    """
    lines = [
        "| row | seeds | success | "
        + " | ".join(BALL_KEYS.values())
        + " | success at end | "
        + " | ".join(f"{name} at end" for name in BALL_KEYS.values())
        + " |",
        "|---|---|" + "---|" * (2 + 2 * len(BALL_KEYS)),
    ]
    for name, runs in sorted(rows.items()):
        steps, matrix = aligned(runs)
        n = len(steps)
        recorded = all(key in run.ball for run in runs for key in BALL_KEYS)
        means = [_ci(np.array([r.ball[k][:n].mean() for r in runs])) if recorded else "-" for k in BALL_KEYS]
        ends = [_ci(np.array([r.ball[k][n - 1] for r in runs])) if recorded else "-" for k in BALL_KEYS]
        lines.append(f"| {name} | {len(runs)} | {_ci(matrix.mean(axis=1))} | {' | '.join(means)} | {_ci(matrix[:, -1])} | "
                     f"{' | '.join(ends)} |")  # fmt: skip
    if SCRIPTED.exists():
        scripted = json.loads(SCRIPTED.read_text())
        for policy in ("random", "expert"):
            row = scripted["rows"][RPM_TASKS[task]][policy]
            values = [f"{row[k]:.2f}" for k in BALL_KEYS]
            lines.append(f"| *{policy} policy* | {scripted['episodes']} episodes | {row['success']:.2f} | "
                         f"{' | '.join(values)} | | {' | '.join([''] * len(BALL_KEYS))} |")  # fmt: skip
    return lines


def table_bw(rows: dict[str, list[Run]]) -> list[str]:
    any_steps = aligned(next(iter(rows.values())))[0]
    # Half the budget and later: on BipedalWalker-v3 every row (zoo settings) starts learning at 10,000 steps,
    # so earlier evaluations compare untrained networks.
    checkpoints = sorted({int(np.argmin(np.abs(any_steps - any_steps[-1] * f))) for f in (0.5, 0.75, 1.0)})
    header = " | ".join(f"return at {int(any_steps[i]):,}" for i in checkpoints)
    late = checkpoints[0]
    # Early against late: "leads early, is overtaken later" reads off the last two columns.
    lines = [
        f"| row | seeds | {header} | return, mean of the evaluations before {int(any_steps[late]):,} "
        f"| return, mean of the evaluations from {int(any_steps[late]):,} |",
        "|---|---|" + "---|" * (len(checkpoints) + 2),
    ]
    for name, runs in sorted(rows.items()):
        _, matrix = aligned(runs)
        cells = " | ".join(_ci(matrix[:, i]) if i < matrix.shape[1] else "-" for i in checkpoints)
        early, later = matrix[:, :late].mean(axis=1), matrix[:, late:].mean(axis=1)
        lines.append(f"| {name} | {len(runs)} | {cells} | {_ci(early)} | {_ci(later)} |")
    return lines


def seed_scores(task: str, runs: list[Run]) -> np.ndarray:
    """One score per seed, the one the tables headline: RPM success over all evaluations, BW return from half the
    budget on."""
    steps, matrix = aligned(runs)
    if task in RPM_TASKS:
        return matrix.mean(axis=1)
    late = int(np.argmin(np.abs(steps - steps[-1] * 0.5)))
    return matrix[:, late:].mean(axis=1)


def aggregate_lines(task: str, rows: dict[str, list[Run]], reps: int = 5000) -> list[str]:
    """
    The aggregate the RL community reads (rliable, Agarwal et al. 2021): the interquartile mean over seeds with a
    95% stratified-bootstrap interval, and the probability that each CAIR row improves on each baseline
    (P(X > Y) over pairs of runs, ties counting half), with its interval. With three seeds the IQM is close to the
    mean, and the intervals are wide: they say how little three seeds pin down.
    """
    from rliable import metrics

    scores = {name: seed_scores(task, runs)[:, None] for name, runs in sorted(rows.items())}  # (seeds, 1 task)
    point, interval = seeded_estimates(scores, lambda x: np.array([metrics.aggregate_iqm(x)]), reps)
    lines = ["| row | IQM over seeds [95% CI] |", "|---|---|"]
    lines += [f"| {name} | {point[name][0]:.2f} [{interval[name][0][0]:.2f}, {interval[name][1][0]:.2f}] |" for name in scores]
    cair = [name for name in scores if name.startswith("cair")]
    baselines = [name for name in scores if not name.startswith("cair")]
    if cair and baselines:
        pairs = {f"{a},{b}": (scores[a], scores[b]) for a in cair for b in baselines}
        p_point, p_interval = seeded_estimates(pairs, metrics.probability_of_improvement, reps)
        lines += ["", "| CAIR row | baseline | P(CAIR > baseline) [95% CI] |", "|---|---|---|"]
        for key in pairs:
            a, b = key.split(",")
            low, high = np.ravel(p_interval[key])
            lines.append(f"| {a} | {b} | {float(np.ravel(p_point[key])[0]):.2f} [{low:.2f}, {high:.2f}] |")
    return lines


def cost_lines(runs: list[Run]) -> list[str]:
    """
    What the profile cost: per row, each cell's wall-clock (one process, evaluations included) and its training
    speed, and the CPU-hours of every finished cell, those left out of the tables included: a cell's wall-clock
    times its torch threads (the cores it asked for).
    """
    lines = [
        "| row | cells | minutes per cell: mean (min-max) | env steps per second | CPU-hours |",
        "|---|---|---|---|---|",
    ]
    by_row = {f"{task}/{name}": rs for task in METRIC for name, rs in sorted(group(runs, task).items())}
    for name, rs in by_row.items():
        minutes = np.array([r.wall_total for r in rs]) / 60
        speed = np.mean([r.budget / r.wall_total for r in rs])
        core_hours = sum(r.wall_total * r.threads for r in rs) / 3600
        lines.append(
            f"| {name} | {len(rs)} | {minutes.mean():.1f} ({minutes.min():.1f}-{minutes.max():.1f}) | {speed:.0f} "
            f"| {core_hours:.2f} |"
        )
    total = sum((r.cost_total or r.wall_total) * r.threads for r in runs) / 3600
    return [
        *lines,
        "",
        f"In all: {len(runs)} cells, {total:.1f} CPU-hours (each cell one process, its wall-clock times its torch "
        "threads; a resumed cell's sittings all count, the work lost after its last checkpoint included). Cells that "
        "shared the machine with other work ran slower than they would alone; a cell's niceness and load average "
        "are in its cell.json.",
    ]


def _counted(counts: Counter[str]) -> str:
    return "; ".join(f"{what}: {n} cell{'s' if n > 1 else ''}" for what, n in counts.most_common())


def code_lines(runs: list[Run]) -> list[str]:
    """Which sb3-cair commits the cells ran, in the order their first cell finished, with when their cells finished."""
    by_code: dict[str, list[Run]] = {}
    for run in sorted(runs, key=lambda r: r.finished):
        by_code.setdefault(run.code, []).append(run)
    lines = ["- sb3-cair commits the cells ran (each cell's `code` in its cell.json), in the order their first cell finished:"]
    for code, rs in by_code.items():
        first, last = rs[0].finished, rs[-1].finished
        when = first if first == last else f"{first} to {last}"
        lines.append(f"  - {code}: {len(rs)} cell{'s' if len(rs) > 1 else ''}, finished {when}")
    return lines


def environment(runs: list[Run]) -> list[str]:
    """The versions this report was made with, and where the cells ran: the processors and torch threads each
    cell's ``cell.json`` records (cells from before it kept their processor say so), not this machine's."""
    import gymnasium
    import mujoco
    import rl_zoo3
    import stable_baselines3
    import torch

    import sb3_cair

    processors = Counter(" then ".join(r.processors) or "not recorded (before cell.json kept it)" for r in runs)
    threads = Counter(f"`--num-threads {r.threads}`" for r in runs)
    return [
        f"- sb3-cair {sb3_cair.__version__} (report made at commit {code_version()}), "
        f"stable-baselines3 {stable_baselines3.__version__}, rl-zoo3 {rl_zoo3.__version__}, "
        f"torch {torch.__version__}, gymnasium {gymnasium.__version__}, "
        f"mujoco {mujoco.__version__}, Python {platform.python_version()}",
        f"- Processors the cells ran on (each sitting's, from its cell.json): {_counted(processors)}. "
        f"This report was made on {cpu_name()}, {os.cpu_count()} cores",
        f"- Each cell one process, no GPU; torch threads (OMP_NUM_THREADS the same): {_counted(threads)}",
    ]


def _show(command: list[str]) -> str:
    """A cell's command as one would type it: ``python`` for the interpreter, the cell's folder as <cell>."""
    shown = ["python", *command[1:]]
    if "-f" in shown:
        shown[shown.index("-f") + 1] = "<cell>/logs"
    return " ".join(shown)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, help="a profile's folder, e.g. benchmarks/results/quick")
    parser.add_argument(
        "--rows",
        nargs="+",
        help="only these rows: a name as in run.py (every task's row of that name) or task/name "
        "(bw/sac); default: every row there",
    )
    parser.add_argument("--out", type=Path, help="the report's file (default: report.md in the results folder)")
    args = parser.parse_args(argv)
    runs = [r for r in load_runs(args.results) if chosen(r, args.rows)]
    out = args.out or args.results / "report.md"  # the figures go beside it
    out.parent.mkdir(parents=True, exist_ok=True)
    if not runs:
        print(f"no finished cells under {args.results}")
        return 1
    report = [
        f"# Benchmark report: {args.results.name}",
        "",
        f"Generated by `python benchmarks/summarize.py {' '.join(argv if argv is not None else sys.argv[1:])}`.",
        "",
    ]
    for task in METRIC:
        rows = group(runs, task)
        if not rows:
            continue
        # Compare on the seeds every row has finished, so each row is measured on the same seeds.
        common = sorted(set.intersection(*({r.seed for r in rs} for rs in rows.values())))
        extra = sorted({f"{name}/seed_{r.seed}" for name, rs in rows.items() for r in rs if r.seed not in common})
        rows = {name: [r for r in rs if r.seed in common] for name, rs in rows.items()}
        report += [f"## {TASK_NAMES[task]}", "", f"Seeds: {common} (the same for every row)."]
        if extra:
            report += [f"Finished but left out until every row has them: {', '.join(extra)}."]
        report += [""]
        if not common:
            continue
        rpm = task in RPM_TASKS
        table = table_rpm(rows) if rpm else table_bw(rows)
        report += with_reference_column(table, rows, "success" if rpm else "return")
        if rpm:
            report += ["", "What happened to the ball (evaluation episodes; mean of all evaluations, and at the end):", ""]
            report += table_ball(task, rows)
        metric = "success, mean of all evaluations" if rpm else "return, mean from half the budget"
        report += ["", f"Aggregate over seeds (rliable; per seed: {metric}):", "", *aggregate_lines(task, rows)]
        report += [""] + [f"![{name}]({name})" for name in plot_task(task, rows, out.parent)] + [""]
        report += ["Commands (the first seed shown; every seed the same but `--seed`):", "", "```"]
        report += sorted({_show(min(rs, key=lambda r: r.seed).command) for rs in rows.values()})
        report += ["```", ""]
    report += ["## Cost", "", *cost_lines(runs), "", "## Environment", "", *environment(runs), *code_lines(runs), ""]
    out.write_text("\n".join(report))
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
