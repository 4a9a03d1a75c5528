"""
The current verdict on each claim, computed from the committed cells: one line per claim, with its headline number
and the results folder it reads. ``tests/test_docs.py`` regenerates the page and compares it with the committed one,
so that a verdict cannot drift from its cells.

    python benchmarks/claims.py          # writes docs/results/verdicts.md and the README's claims table
    python benchmarks/claims.py --check  # exit 1 if either differs from its regeneration

Criteria (the same for every row of a comparison; seeds, budget and evaluations are the folder's):

- "reaches 50%": the mean of three consecutive evaluations reaches 0.5 (30-60 episodes), on each seed; a single
  20-episode evaluation at 0.5 is reached by a policy whose true success is 0.25 in a quarter to two fifths of runs;
- "faster than the baselines": CAIR's mean success over all evaluations (mean over seeds) at least twice the best
  baseline's, and above it on every seed;
- BipedalWalker-v3 "leads early": CAIR's mean return from half the budget above SAC's and TD3's on every seed;
  "overtaken later": a baseline's seed mean above CAIR's at the last evaluation.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from runner.profiles import ENV_CONFIRM_CHOSEN, PROFILES
from runs import Run, group, level, level_reached_at, load_runs, wall_at

RESULTS = Path(__file__).resolve().parent / "results"
PAGE = Path(__file__).resolve().parents[1] / "docs" / "results" / "verdicts.md"


#: what a claim's judge returns from the folder's rows of its task: the verdict, the headline number, the seeds
Judge = Callable[[dict[str, list[Run]]], tuple[str, str, list[int]]]


@dataclass(frozen=True)
class Claim:
    text: str
    task: str  # a task key of runs.TASK_NAMES
    folder: str  # under benchmarks/results
    judge: Judge  # the folder's rows of the task -> (verdict, headline number, seeds judged)
    page: str  # the results page that says more (a document of docs/results)


def _by_seed(runs: list[Run]) -> dict[int, Run]:
    return {r.seed: r for r in runs}


def _common_seeds(rows: dict[str, list[Run]], names: list[str]) -> list[int]:
    seeds = set.intersection(*(set(_by_seed(rows.get(n, []))) for n in names))
    return sorted(seeds)


def _mean_success(run: Run) -> float:
    return float(run.values.mean())


def faster(cair: str, baselines: tuple[str, ...]) -> Judge:
    def judge(rows: dict[str, list[Run]]) -> tuple[str, str, list[int]]:
        present = [b for b in baselines if b in rows]
        seeds = _common_seeds(rows, [cair, *present])
        ours = [_mean_success(_by_seed(rows[cair])[s]) for s in seeds]
        theirs = {b: [_mean_success(_by_seed(rows[b])[s]) for s in seeds] for b in present}
        best = max(theirs, key=lambda b: np.mean(theirs[b]))
        ratio = np.mean(ours) / max(float(np.mean(theirs[best])), 1e-9)
        every_seed = all(o > max(theirs[b][i] for b in present) for i, o in enumerate(ours))
        verdict = "supported" if ratio >= 2 and every_seed else "not supported"
        return (
            verdict,
            f"mean success {np.mean(ours):.2f} against {best}'s {np.mean(theirs[best]):.2f} ({ratio:.2f} times)",
            seeds,
        )

    return judge


def reaches_half(cair: str) -> Judge:
    def judge(rows: dict[str, list[Run]]) -> tuple[str, str, list[int]]:
        runs = sorted(rows[cair], key=lambda r: r.seed)
        best = [float(level(r.values).max()) for r in runs]
        reached = [b >= 0.5 - 1e-9 for b in best]
        minutes = []
        for run, hit in zip(runs, reached, strict=True):
            if hit:
                index = level_reached_at(run.values, 0.5)
                assert index is not None  # (hit: its best level reaches 0.5)
                minutes.append(f"{wall_at(run, index) / 60:.0f} min")
        verdict = "reached on every seed" if all(reached) else f"reached on {sum(reached)} of {len(runs)} seeds"
        shown = " / ".join(f"{b:.2f}" for b in best)
        when = f", after {', '.join(minutes)}" if minutes else ""
        return verdict, f"best level of three evaluations {shown}{when}", [r.seed for r in runs]

    return judge


def bw_leads_early(rows: dict[str, list[Run]]) -> tuple[str, str, list[int]]:
    seeds = _common_seeds(rows, ["cair-seeable", "sac", "td3"])

    def late(run: Run) -> float:
        return float(run.values[run.steps >= run.steps[-1] / 2].mean())

    means = {n: [late(_by_seed(rows[n])[s]) for s in seeds] for n in ("cair-seeable", "sac", "td3")}
    every = all(means["cair-seeable"][i] > max(means["sac"][i], means["td3"][i]) for i in range(len(seeds)))
    above = sum(means["cair-seeable"][i] > max(means["sac"][i], means["td3"][i]) for i in range(len(seeds)))
    return (
        ("supported" if every else "not supported"),
        (
            f"mean return from half the budget: CAIR {np.mean(means['cair-seeable']):.0f}, SAC {np.mean(means['sac']):.0f}, "
            f"TD3 {np.mean(means['td3']):.0f}; CAIR above both on {above} of {len(seeds)} seeds"
        ),
        seeds,
    )


def _seed_mean_curves(
    rows: dict[str, list[Run]], names: tuple[str, ...]
) -> tuple[list[int], dict[str, np.ndarray], np.ndarray]:
    """The seeds every row of ``names`` has, each row's mean over them at each evaluation (up to the shortest run's
    last), and the evaluations' steps."""
    seeds = _common_seeds(rows, list(names))
    n = min(len(_by_seed(rows[name])[s].values) for name in names for s in seeds)
    curves = {name: np.mean([_by_seed(rows[name])[s].values[:n] for s in seeds], axis=0) for name in names}
    return seeds, curves, _by_seed(rows[names[0]])[seeds[0]].steps[:n]


def bw_overtaken(rows: dict[str, list[Run]]) -> tuple[str, str, list[int]]:
    seeds, curves, steps = _seed_mean_curves(rows, ("cair-seeable", "sac", "td3"))
    n = len(steps)
    above = np.maximum(curves["sac"], curves["td3"]) > curves["cair-seeable"]
    shown = bool(above[-1])
    first = next((int(steps[i]) for i in range(n) if above[i:].all()), None)
    since = f"; a baseline above it at every evaluation from {first:,} steps" if first is not None else ""
    return (
        ("shown" if shown else "not shown"),
        (
            f"seed mean at {int(steps[-1]):,} steps: CAIR {curves['cair-seeable'][-1]:.0f}, SAC {curves['sac'][-1]:.0f}, "
            f"TD3 {curves['td3'][-1]:.0f}{since}"
        ),
        seeds,
    )


def bw_above_throughout(cair: str, baselines: tuple[str, ...] = ("sac", "td3"), start: int = 20_000) -> Judge:
    """Issue 49's bars on BipedalWalker-v3: ``cair``'s seed mean above every baseline's at every evaluation from
    ``start`` steps to the last, and at the last evaluation not below SAC's on any seed."""

    def judge(rows: dict[str, list[Run]]) -> tuple[str, str, list[int]]:
        names = (cair, *baselines)
        seeds, curves, steps = _seed_mean_curves(rows, names)
        n = len(steps)
        judged = steps >= start
        best_other = np.max([curves[b] for b in baselines], axis=0)
        above = int((curves[cair][judged] > best_other[judged]).sum())
        not_below = sum(_by_seed(rows[cair])[s].values[n - 1] >= _by_seed(rows["sac"])[s].values[n - 1] for s in seeds)
        met = above == int(judged.sum()) and not_below == len(seeds)
        at_end = ", ".join(f"{name} {curves[name][-1]:.0f}" for name in names)
        return (
            ("supported" if met else "not supported"),
            (
                f"seed mean above {' and '.join(baselines)} at {above} of {int(judged.sum())} evaluations from "
                f"{start:,} steps; at {int(steps[-1]):,}: {at_end}; not below sac on {not_below} of {len(seeds)} seeds"
            ),
            seeds,
        )

    return judge


def once_complete(judge: Judge, names: tuple[str, ...], seeds: tuple[int, ...]) -> Judge:
    """``judge``, once every row of ``names`` has a finished cell on every one of ``seeds``; until then "pending",
    with the count (a confirmation is judged whole, never on the seeds that happen to have finished first)."""

    def pending_or_judged(rows: dict[str, list[Run]]) -> tuple[str, str, list[int]]:
        done = [(n, s) for n in names for s in seeds if s in _by_seed(rows.get(n, []))]
        if len(done) == len(names) * len(seeds):
            return judge(rows)
        return "pending", f"{len(done)} of {len(names) * len(seeds)} cells finished", sorted({s for _, s in done})

    return pending_or_judged


def _seeds(seeds: list[int]) -> str:
    return ", ".join(str(s) for s in seeds)


RPM_BASELINES = ("sac", "td3", "sac-her", "sac-her-6envs")
ENV_CHOSEN_RPMB = ENV_CONFIRM_CHOSEN["rpmb"]  # the setting issue 49's confirmation runs on reading B
ENV_CHOSEN_BW = ENV_CONFIRM_CHOSEN["bw"]  # and on BipedalWalker-v3
CONFIRM_SEEDS = tuple(PROFILES["env-learning-confirm"]["seeds"])
CLAIMS = [
    Claim("CAIR with the seeable teacher leads early", "bw", "long", bw_leads_early, "paper_claims"),
    Claim("CAIR is overtaken later (to 200,000 steps)", "bw", "handover-confirm", bw_overtaken, "paper_claims"),
    Claim("CAIR (push teacher) reaches 50% success within 100,000 steps", "rpm", "long", reaches_half("cair-push"),
          "paper_claims"),
    Claim("CAIR (push teacher) reaches 50% success within 100,000 steps", "rpmb", "long", reaches_half("cair-push"),
          "paper_claims"),
    Claim("CAIR learns much faster than SAC, TD3, HER and 6-worker HER (100,000 steps)", "rpm", "long",
          faster("cair-push", RPM_BASELINES), "paper_claims"),
    Claim("CAIR learns much faster than SAC, TD3, HER and 6-worker HER (100,000 steps)", "rpmb", "long",
          faster("cair-push", RPM_BASELINES), "paper_claims"),
    Claim("CAIR learns much faster than SAC, TD3, HER and 6-worker HER (20,000 steps)", "rpmb", "quick",
          faster("cair-push", RPM_BASELINES), "paper_claims"),
    Claim("DQN-TAMER with a perfect oracle learns faster than DQN (20,000 steps)", "rpmb", "quick",
          faster("dqn-tamer", ("dqn",)), "paper_claims"),
    Claim("(beyond the paper) a hand-over to Env is twice the best baseline (confirmation seeds)", "rpmb",
          "handover-confirm", faster("cair-push-tgamma09-envbc", RPM_BASELINES), "tried"),
    # issue 49's confirmation on seeds 13-15 (which chose nothing) of the setting chosen on seeds 0-2
    Claim("(beyond the paper) CAIR with LayerNorm and Env's episodes reaches 50% success within 100,000 steps "
          "(confirmation seeds)", "rpmb", "env-learning-confirm",
          once_complete(reaches_half(ENV_CHOSEN_RPMB), (ENV_CHOSEN_RPMB,), CONFIRM_SEEDS), "env_learning"),
    Claim("(beyond the paper) CAIR with LayerNorm and Env's episodes learns twice as fast as SAC, TD3 and both HER "
          "rows (100,000 steps, confirmation seeds)", "rpmb", "env-learning-confirm",
          once_complete(faster(ENV_CHOSEN_RPMB, (*RPM_BASELINES, "sac-small")),
                        (ENV_CHOSEN_RPMB, *RPM_BASELINES, "sac-small"), CONFIRM_SEEDS), "env_learning"),
    Claim("(beyond the paper) CAIR with LayerNorm and Env's episodes stays above SAC and TD3 from 20,000 to 200,000 "
          "steps, and ends not below SAC on any seed (confirmation seeds)", "bw", "env-learning-confirm",
          once_complete(bw_above_throughout(ENV_CHOSEN_BW), (ENV_CHOSEN_BW, "sac", "td3"), CONFIRM_SEEDS),
          "env_learning"),
]  # fmt: skip
TASKS = {"bw": "BipedalWalker-v3", "rpm": "Robot Push Multi, reading A", "rpmb": "Robot Push Multi, reading B"}


README = Path(__file__).resolve().parents[1] / "README.md"
README_MARKERS = ("<!-- claims:start (generated by benchmarks/claims.py; do not edit) -->", "<!-- claims:end -->")


def verdicts(results: Path = RESULTS) -> list[tuple[Claim, str, str, list[int]]]:
    """Each claim with its verdict, headline number and the seeds judged, from the cells under ``results``."""
    loaded: dict[str, list[Run]] = {}
    judged = []
    for claim in CLAIMS:
        if claim.folder not in loaded:
            loaded[claim.folder] = load_runs(results / claim.folder)
        judged.append((claim, *claim.judge(group(loaded[claim.folder], claim.task))))
    return judged


def readme_block(judged: list[tuple[Claim, str, str, list[int]]]) -> str:
    """The README's claims table (between its markers): one short line per claim."""
    lines = [README_MARKERS[0], "| claim | task | verdict | number |", "|---|---|---|---|"]
    lines += [f"| {c.text} | {TASKS[c.task]} | **{v}** | {n} |" for c, v, n, _ in judged]
    return "\n".join([*lines, README_MARKERS[1]])


def readme(judged: list[tuple[Claim, str, str, list[int]]], text: str) -> str:
    """``text`` (the README) with its claims table regenerated."""
    start, end = text.index(README_MARKERS[0]), text.index(README_MARKERS[1]) + len(README_MARKERS[1])
    return text[:start] + readme_block(judged) + text[end:]


def page(judged: list[tuple[Claim, str, str, list[int]]]) -> str:
    lines = [
        "# Verdicts",
        "",
        "Generated by `python benchmarks/claims.py` from the committed cells (criteria in its docstring); a test",
        "regenerates this page and compares. Each claim's page has the figures, tables, commands and machines.",
        "",
        "| claim | task | verdict | the number | seeds | cells | more |",
        "|---|---|---|---|---|---|---|",
    ]
    for claim, verdict, number, seeds in judged:
        lines.append(f"| {claim.text} | {TASKS[claim.task]} | **{verdict}** | {number} | {_seeds(seeds)} | "
                     f"`{claim.folder}/{claim.task}` | {{doc}}`{claim.page}` |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=PAGE)
    parser.add_argument("--check", action="store_true", help="compare with the committed page instead of writing")
    args = parser.parse_args(argv)
    judged = verdicts()
    pages = {args.out: page(judged), README: readme(judged, README.read_text())}
    if args.check:
        stale = [path for path, text in pages.items() if not path.exists() or path.read_text() != text]
        for path in stale:
            print(f"{path} differs from its regeneration: run python benchmarks/claims.py")
        return 1 if stale else 0
    for path, text in pages.items():
        path.write_text(text)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
