"""
A confirmation's bars, judged from a results folder written by ``benchmarks/run.py``: the numbers the issues "CAIR
hands control to Env" (``handover-confirm``) and "Env learns from the blend's data" (``env-learning-confirm``) ask
for, computed the same way on the tuning seeds and on the confirmation's, so that no bar is read off by hand.

    python benchmarks/verdict.py benchmarks/results/handover-confirm             # seeds 6-8, writes verdict.md there
    python benchmarks/verdict.py benchmarks/results/env-learning-confirm         # seeds 13-15
    python benchmarks/verdict.py benchmarks/results/long --seeds 0 1 2 --out /tmp/tuning.md  # the tuning seeds

Robot Push Multi (each reading present):

1. the chosen CAIR reaches 50% success within the budget, on each seed, as the mean of three consecutive evaluations
   (a level one lucky evaluation cannot make: issue 50; this bar first read a single evaluation);
2. its mean success (over all evaluations; the mean over seeds) is at least twice the best baseline's.

BipedalWalker-v3:

3. the chosen CAIR's return (mean over seeds) is above SAC's and TD3's at every evaluation from 20,000 steps on;
4. at the last evaluation it is not below SAC on any seed.

Env's learning, on both tasks, where the cells recorded each learner's readings (``evaluations.npz``):

5. Env's critic within what the rewards allow at every evaluation (Robot Push Multi: -110 to +5; BipedalWalker-v3:
   three times SAC's range on the same seed), and its entropy coefficient within ten times SAC's
   (``benchmarks/env_learning.py``'s flags, on every seed);
6. Env's actor alone at 100,000 steps (the mean of the three evaluations up to it) at least at SAC's level there,
   on the seed mean; against the best SAC row of the task (``sac``, and ``sac-small`` where it ran).

The paper's blend (the shipped entry) is judged on the same bars beside it, and on BipedalWalker-v3 the evaluations
where SAC is above it are listed: the crossover the paper describes, shown or shown absent.

Per wall-clock, the same bars with each run read at its last evaluation by a time: on Robot Push Multi by the time
SAC's first seed finished its budget (or ``--minutes``), on BipedalWalker-v3 every minute from when the chosen CAIR
had 20,000 steps on every seed to that time, and at that time for bar 4. CAIR's cells run slower per step than
the baselines' (two learners), so these bars are the harder ones; the machine's load during each cell is shown.

A bar is judged on the seeds that the chosen row and every baseline of the task have finished; cells finished
beyond those are listed, and a bar with a missing row is "not judged", never met.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from env_learning import flags
from runner.profiles import CONFIRM_CHOSEN, ENV_CONFIRM_CHOSEN
from runs import (
    RPM_TASKS,
    TASK_NAMES,
    Run,
    aligned,
    floor_command,
    group,
    held_values,
    level,
    level_reached_at,
    load_runs,
    random_floor,
    seeds_of,
)

from sb3_cair.common.evaluation import wilson_interval

#: the rows of the confirmation profile (``run.py handover-confirm``): the setting chosen on the tuning seeds (the
#: profile's own, reading B's also for reading A) and the paper's blend, per task; every other row of a task whose
#: name does not start with "cair" is a baseline
CHOSEN = {**CONFIRM_CHOSEN, "rpm": CONFIRM_CHOSEN["rpmb"]}
#: a confirmation folder whose chosen rows are not the hand-over's: the env-learning confirmation's (issue 49)
CHOSEN_BY_FOLDER = {"env-learning-confirm": ENV_CONFIRM_CHOSEN}
SAC_ROWS = ("sac", "sac-small")  # bar 6 reads the best of those a task has
ENV_AT = 100_000
PAPER = {"rpmb": "cair-push", "rpm": "cair-push", "bw": "cair-seeable"}
BW_BASELINES = ("sac", "td3")  # bars 3 and 4 name them
SUCCESS_LEVEL = 0.5
BW_FROM = 20_000


def _pick(arguments: list[str] | None, defaults: dict[str, str]) -> dict[str, str]:
    picked = dict(defaults)
    for item in arguments or []:
        task, sep, name = item.partition("/")
        if not sep or task not in TASK_NAMES:
            raise SystemExit(
                f"{item!r}: name a row as task/name, with task one of {sorted(TASK_NAMES)} (e.g. bw/cair-seeable)"
            )
        picked[task] = name
    return picked


def _mark(met: bool | None) -> str:
    return "**met**" if met else "not judged" if met is None else "**missed**"


def first_at(run: Run, at: float = SUCCESS_LEVEL, upto: int | None = None) -> int | None:
    """The index of the last of the run's first three consecutive evaluations whose mean is ``at`` or above (among
    its first ``upto``), None if none is."""
    return level_reached_at(run.values[:upto], at)


def mean_by(run: Run, seconds: float) -> float:
    """The mean of the run's evaluations made by ``seconds`` of training wall-clock (NaN before its first)."""
    done = run.wall <= seconds
    return float(run.values[done].mean()) if done.any() else float("nan")


def held(run: Run, seconds: float) -> float:
    return float(held_values(run, len(run.steps), np.array([seconds]))[0])


def _load(runs: list[Run]) -> str:
    loads = [r.load for r in runs if r.load is not None]
    return f"{np.mean(loads):.1f}" if loads else "not recorded"


def select(rows: dict[str, list[Run]], names: list[str], seeds: list[int] | None) -> tuple[list[int], list[str]]:
    """The seeds every one of ``names`` has finished (within ``seeds``), and the finished cells left out of them."""
    have = [{r.seed for r in rows.get(name, [])} for name in names]
    common = set.intersection(*have) if have else set()
    if seeds is not None:
        common &= set(seeds)
    extra = sorted(f"{name}/seed_{r.seed}" for name in names for r in rows.get(name, []) if r.seed not in common
                   and (seeds is None or r.seed in seeds))  # fmt: skip
    return sorted(common), extra


def judged_runs(rows: dict[str, list[Run]], chosen: str, paper: str, baselines: list[str], seeds: list[int] | None,
                bars: str) -> tuple[list[str], dict[str, list[Run]] | None, list[int]]:  # fmt: skip
    """
    The runs a task's bars are judged on: every CAIR row (the chosen one, and the paper's blend where it ran) and each
    baseline, on the seeds all of them finished, by seed; with the lines that say which. ``None`` for the runs, with
    lines saying why ("not judged"), when the chosen row or a baseline has no finished cell or no seed is common.
    """
    missing = [name for name in (chosen, *baselines) if name not in rows] + ([] if baselines else ["every baseline"])
    if missing:
        return [f"{bars}: not judged (no finished cell of {', '.join(missing)}).", ""], None, []
    names = [*(name for name in (chosen, paper) if name in rows), *baselines]
    common, extra = select(rows, names, seeds)
    lines = [f"Seeds judged: {common} (finished by {', '.join(names)})."]
    if extra:
        lines += [f"Finished, left out until every row has them: {', '.join(extra)}."]
    if not common:
        return [*lines, "", f"{bars}: not judged (no seed finished by every row).", ""], None, []
    return lines, {name: sorted((r for r in rows[name] if r.seed in common), key=lambda r: r.seed) for name in names}, common


def load_line(runs: dict[str, list[Run]]) -> list[str]:
    """The machine's mean load average during each row's cells (what the wall-clock bars ran under), and, where the
    cells differ in them, their torch threads and processors: a wall-clock bar then compares unlike machines."""
    lines = [f"Mean load average during the cells, per row: {'; '.join(f'{n} {_load(rs)}' for n, rs in runs.items())}."]
    every = [r for rs in runs.values() for r in rs]
    if len({r.threads for r in every}) > 1:
        per_row = "; ".join(f"{n} {'/'.join(str(r.threads) for r in rs)}" for n, rs in runs.items())
        lines += [f"**The cells ran on different torch threads** (per row, by seed: {per_row}): the wall-clock bars "
                  "compare unlike runs."]  # fmt: skip
    named = {p for r in every for p in r.processors}
    if len(named) > 1 or (named and any(not r.processors for r in every)):
        per_row = "; ".join(f"{n} {' / '.join(', '.join(r.processors) or 'not recorded' for r in rs)}"
                            for n, rs in runs.items())  # fmt: skip
        lines += [f"**The cells ran on different or unrecorded processors** (per row, by seed: {per_row}; cells "
                  "recorded it from 2026-12-20 on): the wall-clock bars may compare unlike machines."]  # fmt: skip
    return [*lines, ""]


def reference_seconds(rows: dict[str, list[Run]], seeds: list[int]) -> float | None:
    """When SAC's first seed had made its last evaluation: the time the runs are compared at, per wall-clock."""
    sac = [r for r in rows.get("sac", []) if r.seed in seeds]
    return float(min(np.nanmax(r.wall) for r in sac)) if sac else None


def floor_lines(task: str, rows: dict[str, list[Run]]) -> list[str]:
    """The random policy's success on the resets these rows' evaluations played (every 5,000 steps, 20 episodes: the
    ``long`` schedule of ``random_floor.py``, on the rows' seeds), with its Wilson interval: the floor every row is
    read against."""
    seeds = seeds_of(rows)
    floor = random_floor(task, "long", seeds)
    shown = ", ".join(map(str, seeds))
    if floor is None:
        command = floor_command(seeds, "--schedules", "long", "final")
        return ["", f"The random policy was not measured on the resets of seeds {shown}: `{command}`."]
    rate, episodes = floor
    low, high = wilson_interval(round(rate * episodes), episodes)
    return ["", f"A random policy on the same evaluation resets (seeds {shown}): {rate:.2f} [{low:.2f}, {high:.2f}] "
            f"over {episodes:,} episodes (`benchmarks/results/random_floor.json`): the floor every row is read "
            "against."]  # fmt: skip


def rpm_lines(task: str, rows: dict[str, list[Run]], chosen: str, paper: str, seeds: list[int] | None,
              minutes: float | None) -> list[str]:  # fmt: skip
    baselines = sorted(name for name in rows if not name.startswith("cair"))
    judged, runs, common = judged_runs(rows, chosen, paper, baselines, seeds, "Bars 1 and 2")
    lines = [f"## {TASK_NAMES[task]}", "", *judged]
    if runs is None:
        return lines
    cair = [name for name in (chosen, paper) if name in runs]
    t_ref = minutes * 60 if minutes is not None else reference_seconds(rows, common)
    by = f"by {t_ref / 60:.1f} min" if t_ref is not None else "by SAC's time (no SAC row)"
    lines += [
        "",
        f"| row | seed | first 3 evaluations averaging {SUCCESS_LEVEL:.0%} (steps; minutes) | best evaluation | mean success "
        f"| mean success {by} | wall-clock (min) | load average |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rs in runs.items():
        for run in rs:
            i = first_at(run)
            when = f"{int(run.steps[i]):,}; {run.wall[i] / 60:.1f}" if i is not None else "never"
            wc = f"{mean_by(run, t_ref):.2f}" if t_ref is not None else "-"
            load = f"{run.load:.1f}" if run.load is not None else "-"
            lines.append(f"| {name} | {run.seed} | {when} | {run.values.max():.2f} | {run.values.mean():.2f} | {wc} | "
                         f"{run.wall_total / 60:.1f} | {load} |")  # fmt: skip
    lines += floor_lines(task, rows)
    lines += [""]
    means = {name: float(np.mean([r.values.mean() for r in rs])) for name, rs in runs.items()}
    best = max(baselines, key=lambda n: means[n])
    for name in cair:
        reached = [r.seed for r in runs[name] if first_at(r) is not None]
        bar1 = len(reached) == len(common)
        ratio = means[name] / means[best] if means[best] > 0 else float("inf")
        role = "chosen setting" if name == chosen else "paper's blend"
        lines += [
            f"**{name}** ({role}):",
            f"- Bar 1, {SUCCESS_LEVEL:.0%} as the mean of 3 evaluations in a row, on every seed: {_mark(bar1)} "
            f"(on {len(reached)} of {len(common)} seeds{': ' + ', '.join(map(str, reached)) if reached else ''}).",
            f"- Bar 2, mean success at least twice the best baseline's: {_mark(ratio >= 2)} "
            f"({means[name]:.2f} against {best}'s {means[best]:.2f}: {ratio:.2f}x).",
        ]
        if t_ref is not None:
            wc_reached = [r.seed for r in runs[name] if first_at(r, upto=int((r.wall <= t_ref).sum())) is not None]
            wc_means = {n: float(np.nanmean([mean_by(r, t_ref) for r in rs])) for n, rs in runs.items()}
            wc_best = max(baselines, key=lambda n: wc_means[n])
            wc_ratio = wc_means[name] / wc_means[wc_best] if wc_means[wc_best] > 0 else float("inf")
            lines += [
                f"- Per wall-clock, {by}: bar 1 {_mark(len(wc_reached) == len(common))} (on {len(wc_reached)} of "
                f"{len(common)} seeds); bar 2 {_mark(wc_ratio >= 2)} ({wc_means[name]:.2f} against {wc_best}'s "
                f"{wc_means[wc_best]:.2f}: {wc_ratio:.2f}x).",
            ]
        lines += [""]
    return [*lines, *load_line(runs)]


def bw_lines(rows: dict[str, list[Run]], chosen: str, paper: str, seeds: list[int] | None) -> list[str]:
    judged, runs, common = judged_runs(rows, chosen, paper, list(BW_BASELINES), seeds, "Bars 3 and 4")
    lines = [f"## {TASK_NAMES['bw']}", "", *judged]
    if runs is None:
        return lines
    cair = [name for name in (chosen, paper) if name in runs]
    steps = aligned([r for rs in runs.values() for r in rs])[0]
    curves = {name: aligned(rs)[1][:, : len(steps)].mean(axis=0) for name, rs in runs.items()}
    late = steps >= BW_FROM
    lines += ["", "| steps | " + " | ".join(runs) + " |", "|---|" + "---|" * len(runs)]
    lines += [
        f"| {int(s):,} | " + " | ".join(f"{curves[n][i]:.1f}" for n in runs) + " |" for i, s in enumerate(steps) if late[i]
    ]
    t_ref = reference_seconds(rows, common)
    lines += [""]
    for name in cair:
        above = np.all([curves[name] > curves[b] for b in BW_BASELINES], axis=0)
        below = [f"{int(s):,}" for s, ok in zip(steps[late], above[late], strict=True) if not ok]
        last = {r.seed: r.values[len(steps) - 1] for r in runs[name]}
        sac_last = {r.seed: r.values[len(steps) - 1] for r in runs["sac"]}
        behind = [s for s in common if last[s] < sac_last[s]]
        role = "chosen setting" if name == chosen else "paper's blend"
        lines += [
            f"**{name}** ({role}):",
            f"- Bar 3, above SAC and TD3 at every evaluation from {BW_FROM:,} steps (seed means): {_mark(not below)}"
            + (f" (not above at {', '.join(below)})." if below else f" ({int(late.sum())} evaluations)."),
            f"- Bar 4, not below SAC at the last evaluation ({int(steps[-1]):,}) on any seed: {_mark(not behind)} ("
            + ", ".join(f"seed {s}: {last[s]:.1f} against {sac_last[s]:.1f}" for s in common)
            + ").",
        ]
        if t_ref is not None:
            start = max(float(r.wall[np.nonzero(r.steps >= BW_FROM)[0][0]]) for r in runs[name])
            grid = np.arange(start, t_ref + 1e-9, 60.0)
            if len(grid):
                seed_mean = {n: np.nanmean([held_values(r, len(r.steps), grid) for r in rs], axis=0) for n, rs in runs.items()}
                wc_above = np.all([seed_mean[name] > seed_mean[b] for b in BW_BASELINES], axis=0)
                miss = grid[~wc_above] / 60
                held_last = {r.seed: held(r, t_ref) for r in runs[name]}
                sac_held = {r.seed: held(r, t_ref) for r in runs["sac"]}
                wc_behind = [s for s in common if held_last[s] < sac_held[s]]
                lines += [
                    f"- Per wall-clock, every minute from {start / 60:.1f} to {t_ref / 60:.1f} min: bar 3 "
                    f"{_mark(not len(miss))}"
                    + (f" (not above at {len(miss)} of {len(grid)} minutes, first at {miss[0]:.0f} min)" if len(miss) else "")
                    + f"; bar 4 at {t_ref / 60:.1f} min {_mark(not wc_behind)} ("
                    + ", ".join(f"seed {s}: {held_last[s]:.1f} against {sac_held[s]:.1f}" for s in common)
                    + ").",
                ]
            else:
                lines += [f"- Per wall-clock: not judged (SAC had finished before {name} had {BW_FROM:,} steps)."]
        lines += [""]
    if paper in runs:
        over = [f"{int(s):,}" for i, s in enumerate(steps) if late[i] and curves["sac"][i] > curves[paper][i]]
        where = ", ".join(over) if over else f"no evaluation from {BW_FROM:,} steps to {int(steps[-1]):,}"
        lines += [f"The crossover: SAC's seed mean is above {paper}'s at {where}.", ""]
    return [*lines, *load_line(runs)]


def env_lines(task: str, rows: dict[str, list[Run]], chosen: str, paper: str, seeds: list[int] | None) -> list[str]:
    """Bars 5 and 6 of one task: Env's critic and entropy coefficient in range, and Env's actor alone at SAC's level
    at 100,000 steps; judged on the seeds the chosen row and the task's SAC rows have finished."""
    sacs = [name for name in SAC_ROWS if name in rows]
    judged, runs, common = judged_runs(rows, chosen, paper, sacs, seeds, "Bars 5 and 6")
    lines = [f"### {TASK_NAMES[task]}: Env's learning", "", *judged]
    if runs is None:
        return lines
    cair = [name for name in (chosen, paper) if name in runs]
    sac_by_seed = {r.seed: r for r in runs.get("sac", [])}

    def at(values: np.ndarray, steps: np.ndarray) -> float:
        upto = int(np.searchsorted(steps, ENV_AT, side="right"))  # the evaluations made by ENV_AT steps
        levels = level(values[:upto])
        return float(levels[-1]) if len(levels) else float("nan")

    sac_level = {n: float(np.mean([at(r.values, r.steps) for r in runs[n]])) for n in sacs}
    best = max(sacs, key=lambda n: sac_level[n])
    lines += [""]
    for name in cair:
        role = "chosen setting" if name == chosen else "paper's blend"
        lines += [f"**{name}** ({role}):"]
        if not all("q_mean" in r.readings for r in runs[name]):
            lines += ["- Bar 5: not judged (its cells did not record Env's critic).", ""]
            continue
        found = {r.seed: flags(task, r, sac_by_seed.get(r.seed)) for r in runs[name]}
        out = [f"seed {seed}: {'; '.join(f)}" for seed, f in found.items() if f]
        seeds_shown = f"seed{'s' * (len(common) > 1)} {', '.join(map(str, common))}"
        lines += [f"- Bar 5, Env's critic and entropy coefficient in range on every seed: {_mark(not out)}"
                  + (f" ({'; '.join(out)})." if out else f" ({seeds_shown}).")]  # fmt: skip
        env = [r.alone.get("env") for r in runs[name]]
        if any(v is None for v in env) or runs[name][0].steps[-1] < ENV_AT:
            lines += [f"- Bar 6: not judged (no reading of Env's actor alone at {ENV_AT:,} steps).", ""]
            continue
        levels = [at(v, r.steps) for v, r in zip(env, runs[name], strict=True)]  # type: ignore[arg-type]
        mean = float(np.mean(levels))
        per_seed = ", ".join(f"seed {r.seed}: {v:.2f}" for r, v in zip(runs[name], levels, strict=True))
        lines += [f"- Bar 6, Env alone at {ENV_AT:,} steps at least at SAC's level: {_mark(mean >= sac_level[best])} "
                  f"({mean:.2f} against {best}'s {sac_level[best]:.2f}; {per_seed}).", ""]  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, help="a profile's folder, e.g. benchmarks/results/handover-confirm")
    parser.add_argument("--chosen", nargs="+", help="the setting judged, per task as task/name (default: the confirmation's)")
    parser.add_argument(
        "--paper", nargs="+", help="the paper's blend beside it, per task as task/name (default: the shipped entry)"
    )
    parser.add_argument("--seeds", nargs="+", type=int, help="judge only these seeds (default: every seed all rows finished)")
    parser.add_argument(
        "--minutes", type=float, help="Robot Push Multi per wall-clock at this time (default: SAC's first seed's end)"
    )
    parser.add_argument("--out", type=Path, help="the verdict's file (default: verdict.md in the results folder)")
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        parser.error(
            f"{args.results} is not a folder: give a profile's results folder, e.g. benchmarks/results/handover-confirm"
        )
    defaults = {**CHOSEN, **CHOSEN_BY_FOLDER.get(args.results.name, {})}
    chosen, paper = _pick(args.chosen, defaults), _pick(args.paper, PAPER)
    runs = load_runs(args.results)
    shown = " ".join(argv if argv is not None else sys.argv[1:])
    report = [
        f"# The confirmation's bars: {args.results.name}",
        "",
        f"Generated by `python benchmarks/verdict.py {shown}`.",
        "",
    ]
    for task in TASK_NAMES:
        rows = group(runs, task)
        if not rows:
            continue
        report += (rpm_lines(task, rows, chosen[task], paper[task], args.seeds, args.minutes) if task in RPM_TASKS
                   else bw_lines(rows, chosen[task], paper[task], args.seeds))  # fmt: skip
        if any(r.readings for rs in rows.values() for r in rs):  # cells from before issue 49 recorded no readings
            report += env_lines(task, rows, chosen[task], paper[task], args.seeds)
    if not runs:
        report += [f"No finished cells under {args.results}: nothing judged."]
    out = args.out or args.results / "verdict.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(report) + "\n")
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
