"""
The report of a profile folder on Env's learning from the blend's data (issue 49): for every CAIR row, what the blend,
Env's actor alone and Teach's actor alone reach at each evaluation, and whether each learner's critic stayed in the
range its rewards allow; SAC beside, on the same seeds.

    python benchmarks/env_learning.py benchmarks/results/env_learning --out docs/results/env_learning_report.md
    python benchmarks/env_learning.py benchmarks/results/env_learning --inside benchmarks/results/env_learning/inside.json

Success (Robot Push Multi) or return (BipedalWalker-v3) of each policy is the mean over the run's evaluations and the
mean of its last three ("at the end"); "best level" is the best mean of three consecutive evaluations (a level one
lucky evaluation cannot make). A critic's reading at an evaluation is the mean, over the states the blend's
evaluation visited, of the lower twin's value of its own actor's deterministic action (``q_mean``). A cell is flagged
"out of range" when Env's reading leaves ``runs.CRITIC_RANGE`` at any evaluation (Robot Push Multi: [-110, +5]) or,
on BipedalWalker-v3, three times SAC's range on the same seed; and when Env's entropy coefficient exceeds ten times
SAC's largest on the same seed; SAC's own critic is read against the rewards' bound (Robot Push Multi). Values are
per seed, then the mean over seeds. The final evaluation (where the cells have one: ``benchmarks/final_eval.py``)
plays 100 episodes a seed with the final model on resets no periodic evaluation plays; its successes are pooled over
the seeds, with a Wilson 95% interval.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from runner.cell import option
from runs import CRITIC_RANGE, METRIC, RPM_TASKS, Run, floor_command, group, level, load_runs, random_floor, seeds_of

from sb3_cair.common.evaluation import wilson_interval

POLICIES = (("blend", "CAIR (blend)"), ("env", "Env alone"), ("teach", "Teach alone"))


def schedule_of(runs: list[Run]) -> str:
    """The random_floor.py schedule whose resets these runs' evaluations played: the env-learning profile's (every
    2,500 steps) or the long one's (every 5,000, as env-learning-100k)."""
    gaps = {int(np.diff(r.steps[:2])[0]) for r in runs if len(r.steps) > 1}
    return "long" if gaps == {5_000} else "env-learning"


def learner(run: Run) -> str:
    """What a row without per-learner readings trains, for the tables' policy column: its zoo algorithm (SAC, TD3),
    with HER where its entry's file is a HER one or it trains on a goal-dict id (HER's)."""
    algo = option(run.command, "--algo", "sac").upper()
    her = "her" in option(run.command, "-conf") or option(run.command, "--env").endswith("Goal-v0")
    return f"{algo}+HER" if her else algo


def curve(run: Run, policy: str) -> np.ndarray | None:
    """A run's metric for one policy at each evaluation: the blend's is the run's own (SAC's too)."""
    return run.values if policy == "blend" else run.alone.get(policy)


def critic_range(task: str, run: Run, sac: Run | None) -> tuple[float, float] | None:
    """The range Env's critic may hold on ``task``: the rewards' bound, or three times SAC's on the same seed."""
    if task in CRITIC_RANGE:
        return CRITIC_RANGE[task]
    if sac is None or "q_mean" not in sac.readings:
        return None
    low, high = np.nanmin(sac.readings["q_mean"]), np.nanmax(sac.readings["q_mean"])
    return (min(3 * low, low / 3), max(3 * high, high / 3))


def flags(task: str, run: Run, sac: Run | None) -> list[str]:
    """What is out of range in one CAIR cell: Env's critic, Teach's critic (feedback +-1: +-100 at gamma 0.99), the
    entropy coefficient against SAC's."""
    found = []
    allowed = critic_range(task, run, sac)
    q = run.readings.get("q_mean")
    if allowed is not None and q is not None and (np.nanmin(q) < allowed[0] or np.nanmax(q) > allowed[1]):
        found.append(f"Env critic {np.nanmin(q):+,.0f} to {np.nanmax(q):+,.0f}")
    teach_q = run.readings.get("teach_q_mean")
    if teach_q is not None and np.nanmax(np.abs(teach_q)) > 110:
        found.append(f"Teach critic {np.nanmin(teach_q):+,.0f} to {np.nanmax(teach_q):+,.0f}")
    ratio = entropy_ratio(run, sac)
    if ratio is not None and ratio > 10:
        found.append(f"entropy coefficient {ratio:.0f}x SAC's")
    return found


def entropy_ratio(run: Run, sac: Run | None) -> float | None:
    """The largest ratio of Env's entropy coefficient to SAC's at the same evaluation, from a quarter of the budget
    (both start at 1 and fall over the first evaluations); None without both readings."""
    ent, sac_ent = run.readings.get("ent_coef"), sac.readings.get("ent_coef") if sac is not None else None
    if ent is None or sac_ent is None:
        return None
    n = min(len(ent), len(sac_ent))
    late = slice(n // 4, n)
    return float(np.nanmax(ent[:n][late] / sac_ent[:n][late]))


def _fmt(values: list[float], digits: int) -> str:
    shown = [f"{v:.{digits}f}" if np.isfinite(v) else "-" for v in values]
    finite = [v for v in values if np.isfinite(v)]
    mean = f"{np.mean(finite):.{digits}f}" if finite else "-"
    return f"{mean} ({' / '.join(shown)})"


def row_table(task: str, rows: dict[str, list[Run]], sac_name: str) -> list[str]:
    digits = 2 if task in RPM_TASKS else 0
    header = "| row | seeds | policy | mean over the run | at the end (last 3) | best level (3 evaluations) |"
    lines = [header, "|---|---|---|---|---|---|"]
    for name in sorted(rows, key=lambda n: (n != sac_name, n)):
        runs = sorted(rows[name], key=lambda r: r.seed)
        seeds = ", ".join(str(r.seed) for r in runs)
        for policy, label in POLICIES:
            curves = [curve(r, policy) for r in runs]
            if any(c is None for c in curves):
                continue
            means = [float(np.mean(c)) for c in curves]
            ends = [float(np.mean(c[-3:])) for c in curves]
            best = [float(level(c).max()) if len(level(c)) else float("nan") for c in curves]
            shown = learner(runs[0]) if not runs[0].alone else label
            lines.append(f"| {name} | {seeds} | {shown} | {_fmt(means, digits)} | {_fmt(ends, digits)} | "
                         f"{_fmt(best, digits)} |")  # fmt: skip
    return lines


def final_table(task: str, rows: dict[str, list[Run]], sac_name: str) -> list[str]:
    """Each row's final evaluations (100 episodes a seed on resets no periodic evaluation plays): per policy, the
    successes pooled over its seeds with a Wilson 95% interval, and each seed's rate; rows without any: none."""
    if task not in RPM_TASKS:
        return []
    lines = ["| row | policy | seeds | success, pooled [95% interval] | per seed |", "|---|---|---|---|---|"]
    for name in sorted(rows, key=lambda n: (n != sac_name, n)):
        runs = sorted((r for r in rows[name] if r.final is not None), key=lambda r: r.seed)
        for policy, label in POLICIES:
            found = [(r.seed, r.final.get("policy" if policy == "blend" else policy)) for r in runs]  # type: ignore[union-attr]
            found = [(seed, f) for seed, f in found if f is not None and "successes" in f]
            if not found:
                continue
            hits, n = sum(f["successes"] for _, f in found), sum(f["episodes"] for _, f in found)
            low, high = wilson_interval(hits, n)
            shown = learner(runs[0]) if not runs[0].alone else label
            seeds = ", ".join(str(seed) for seed, _ in found)
            per_seed = " / ".join(f"{f['success_rate']:.2f}" for _, f in found)
            lines.append(f"| {name} | {shown} | {seeds} | {hits / n:.2f} [{low:.2f}, {high:.2f}] | {per_seed} |")
    if len(lines) == 2:
        return []
    return lines + floor_line(task, rows, "final")


def floor_line(task: str, rows: dict[str, list[Run]], schedule: str) -> list[str]:
    """The random policy's success on the resets these rows' evaluations of ``schedule`` played (their seeds'), or
    where those were not measured, the command that measures them."""
    seeds = seeds_of(rows)
    floor = random_floor(task, schedule, seeds)
    if floor is not None:
        return ["", f"The random policy on the same resets (seeds {', '.join(map(str, seeds))}): {floor[0]:.3f} over "
                f"{floor[1]} episodes."]  # fmt: skip
    if task not in RPM_TASKS:
        return []
    return ["", f"The random policy was not measured on these seeds' resets: `{floor_command(seeds)}`."]


def critic_table(task: str, rows: dict[str, list[Run]], sac_name: str) -> list[str]:
    sac_by_seed = {r.seed: r for r in rows.get(sac_name, [])}
    lines = ["| row | seed | Env critic, min to max | at the end | Env entropy coef. at the end (largest ratio to SAC's) "
             "| Teach critic, min to max | out of range |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name in sorted(rows, key=lambda n: (n != sac_name, n)):
        for run in sorted(rows[name], key=lambda r: r.seed):
            q, ent, tq = (run.readings.get(k) for k in ("q_mean", "ent_coef", "teach_q_mean"))
            if q is None:
                continue
            teach = f"{np.nanmin(tq):+,.1f} to {np.nanmax(tq):+,.1f}" if tq is not None else "-"
            sac = sac_by_seed.get(run.seed)
            if name != sac_name:
                found = "; ".join(flags(task, run, sac)) or "none"
            else:  # SAC's own critic against the rewards' bound (on BipedalWalker-v3 it is the reference: none)
                allowed = critic_range(task, run, None)
                out = allowed is not None and (np.nanmin(q) < allowed[0] or np.nanmax(q) > allowed[1])
                found = f"critic {np.nanmin(q):+,.0f} to {np.nanmax(q):+,.0f}" if out else "-" if allowed is None else "none"
            ratio = entropy_ratio(run, sac) if name != sac_name else None
            entropy = "-" if ent is None else f"{ent[-1]:.3f}" + (f" ({ratio:.1f}x)" if ratio is not None else "")
            lines.append(f"| {name} | {run.seed} | {np.nanmin(q):+,.1f} to {np.nanmax(q):+,.1f} | {q[-1]:+,.1f} | "
                         f"{entropy} | {teach} | {found} |")  # fmt: skip
    return lines


def plot(task: str, rows: dict[str, list[Run]], sac_name: str, out: Path, stem: str = "env_learning") -> str:
    """The figure of one task's rows, ``<stem>_<task>.png`` in ``out`` (the stem: the results folder's name, so that
    two profiles' reports in one folder keep their own figures); returns its name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted(n for n in rows if n != sac_name)
    fig, axes = plt.subplots(2, len(names), figsize=(3.2 * len(names), 5.6), sharex=True, squeeze=False)
    sac = rows.get(sac_name, [])
    seeds = seeds_of(rows)  # the profile's: the resets the floor is read on
    for column, name in enumerate(names):
        ax, critic_ax = axes[0, column], axes[1, column]
        runs = rows[name]
        n = min(len(r.steps) for r in runs)
        steps = runs[0].steps[:n] / 1000
        for policy, label in POLICIES:
            curves = [curve(r, policy) for r in runs]
            if all(c is not None for c in curves):
                ax.plot(steps, np.mean([c[:n] for c in curves], axis=0), label=label)  # type: ignore[index]
        if sac:
            m = min(n, *(len(r.steps) for r in sac))
            ax.plot(steps[:m], np.mean([r.values[:m] for r in sac], axis=0), "k--", label="SAC")
        floor = random_floor(task, schedule_of(runs), seeds)
        if floor is not None:
            ax.axhline(floor[0], color="grey", lw=1, ls=":", label="random policy")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel(METRIC[task][0] if column == 0 else "")
        for run in runs:
            if "q_mean" in run.readings:
                critic_ax.plot(steps, run.readings["q_mean"][:n], color="C1", alpha=0.7)
        for run in sac:
            if "q_mean" in run.readings:
                critic_ax.plot(run.steps / 1000, run.readings["q_mean"], "k--", alpha=0.5)
        if task in CRITIC_RANGE:
            critic_ax.axhspan(*CRITIC_RANGE[task], color="green", alpha=0.1)
        critic_ax.set_yscale("symlog", linthresh=100)
        critic_ax.set_xlabel("env steps (thousands)")
        critic_ax.set_ylabel("Env critic (SAC dashed)" if column == 0 else "")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    name = f"{stem}_{task}.png"
    fig.savefig(out / name, dpi=90)
    plt.close(fig)
    return name


def _template(command: list[str]) -> str:
    """A cell's command with its seed as SEED, and the interpreter as ``python``."""
    shown = ["python" if i == 0 else ("SEED" if command[i - 1] == "--seed" else part) for i, part in enumerate(command)]
    return " ".join(f'"{part}"' if " " in part else part for part in shown)


def cell_lines(runs: list[Run]) -> list[str]:
    """Per row: its command (seed as SEED), the minutes a cell took, the machine's load and the processors."""
    lines = []
    for name, cells in sorted(group(runs, runs[0].task).items()):
        minutes = ", ".join(f"{r.wall_total / 60:.1f}" for r in sorted(cells, key=lambda r: r.seed))
        loads = [r.load for r in cells if r.load is not None]
        cpus = sorted({cpu for r in cells for cpu in r.processors}) or ["not recorded"]
        threads = sorted({r.threads for r in cells})
        lines += [f"- `{name}`: {minutes} min a cell (seeds in order), load average {np.mean(loads):.1f}, "
                  f"{', '.join(cpus)}, {'/'.join(map(str, threads))} torch thread(s), code "
                  f"{', '.join(sorted({r.code for r in cells}))}" if loads else f"- `{name}`: {minutes} min a cell",
                  f"  `{_template(cells[0].command)}`"]  # fmt: skip
    return lines


def report(results: Path, out: Path, sac_name: str = "sac-small") -> str:
    runs = load_runs(results)
    lines = [f"# Env learning from the blend's data: `{results.name}`", "",
             f"Generated by `python benchmarks/env_learning.py {results} --out {out}` from the cells' `evaluations.npz`; "
             "see the script's docstring for each column.", ""]  # fmt: skip
    asked = sac_name
    for task in METRIC:
        grouped = group(runs, task)
        # the SAC row asked for, else the task's plain "sac" (BipedalWalker-v3's rows use the zoo's entry, 400x300)
        sac_name = asked if asked in grouped or "sac" not in grouped else "sac"
        # the learnability ladder's rungs (SAC on other rewards: runner.rows.LADDER_ROWS) have a section of their own
        ladder = {n: rs for n, rs in grouped.items() if n.startswith(f"{sac_name}-")}
        rows = {n: rs for n, rs in grouped.items() if n not in ladder}
        if not rows:
            continue
        lines += [f"## {task}", "", "### What each policy reaches", "", *row_table(task, rows, sac_name), ""]
        final = final_table(task, rows, sac_name)
        if final:
            lines += ["### The final evaluation (100 episodes a seed)", "", *final, ""]
        lines += ["### The critics", "", *critic_table(task, rows, sac_name), ""]
        if ladder:
            rungs = {n: rs for n, rs in {sac_name: rows.get(sac_name, []), **ladder}.items() if rs}
            lines += ["### The ladder: SAC on each reward (success by the task's rule)", "",
                      *row_table(task, rungs, sac_name), ""]  # fmt: skip
            final = final_table(task, rungs, sac_name)
            lines += [*final, ""] if final else []
        lines += [f"![{task}]({plot(task, rows, sac_name, out.parent, results.name)})", ""]
        lines += ["### Cells", "", *cell_lines([r for r in runs if r.task == task]), ""]
    return "\n".join(lines)


def inside(cell: Path, steps: int = 300, seed: int = 123) -> dict:
    """
    What a finished CAIR cell's final model does inside, on the states its blend visits acting deterministically
    (``steps`` steps from a reset seeded with ``seed``): the size of each actor's pre-squash mean (``|mu| > 2`` is
    deep in tanh's flat region), Env's std, Env's critic's value of Env's and of Teach's deterministic action and the
    share of states where it rates Teach's higher, Env's log-probability and entropy coefficient.
    """
    import torch as th
    from diagnose import find_run, make_env

    from sb3_cair import CAIR

    model_path, env_id, hyperparams = find_run(cell)  # (the final model, as diagnose.py reads a cell)
    env = make_env(env_id, hyperparams)
    model = CAIR.load(model_path, env=env, buffer_size=1, teach_buffer_size=1)
    states, (obs, _) = [], env.reset(seed=seed)
    for _ in range(steps):
        action, _ = model.predict(obs, deterministic=True)
        states.append(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    batch = th.as_tensor(np.array(states))
    with th.no_grad():
        mean_env, log_std, _ = model.actor.get_action_dist_params(batch)
        mean_teach, _, _ = model.teach_actor.get_action_dist_params(batch)
        q_env = th.min(*model.critic(batch, th.tanh(mean_env)))
        q_teach = th.min(*model.critic(batch, th.tanh(mean_teach)))
        _, log_prob = model.actor.action_log_prob(batch)
    return {
        "env_mean_abs": float(mean_env.abs().mean()), "env_mean_saturated": float((mean_env.abs() > 2).float().mean()),
        "teach_mean_abs": float(mean_teach.abs().mean()), "env_std": float(log_std.exp().mean()),
        "q_env_action": float(q_env.mean()), "q_teach_action": float(q_teach.mean()),
        "share_teach_rated_higher": float((q_teach > q_env).float().mean()), "env_log_prob": float(log_prob.mean()),
        "env_ent_coef": float(th.exp(model.log_ent_coef.detach()).mean()) if model.log_ent_coef is not None else None,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, help="a profile's folder (e.g. benchmarks/results/env_learning)")
    parser.add_argument("--out", type=Path, help="the report's path (default: report.md in the folder)")
    parser.add_argument("--sac", default="sac-small",
                        help="the SAC row the CAIR rows are compared with (a task without it: its row 'sac')")  # fmt: skip
    parser.add_argument("--inside", type=Path, metavar="JSON", help="instead: each done CAIR cell's model inside")
    args = parser.parse_args(argv)
    if args.inside is not None:
        import torch as th

        th.set_num_threads(1)
        done = [c.parent for c in args.results.glob("*/cair-*/seed_*/cell.json") if '"done"' in c.read_text()]
        cells = sorted(cell for cell in done if list(cell.glob("logs/cair/*/*.zip")))  # (models stay on their machine)
        found = {str(cell.relative_to(args.results)): inside(cell) for cell in cells}
        command = f"python benchmarks/env_learning.py {args.results} --inside {args.inside}"
        args.inside.write_text(json.dumps({"command": command, "cells": found}, indent=1) + "\n")
        for name, values in found.items():
            print(name, {k: round(v, 3) if isinstance(v, float) else v for k, v in values.items()})
        return 0
    out = args.out or args.results / "report.md"
    out.write_text(report(args.results, out, args.sac) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
