"""
A results folder written by ``benchmarks/run.py`` as runs: each finished cell's evaluations (the metric, the
return and, on Robot Push Multi, what happened to the ball, at each evaluation point) with its training wall-clock
at those points and its record. ``summarize.py`` and ``per_seed.py`` report them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from runner.cell import monitor_timeline, run_folders, threads_of

from sb3_cair.common.evaluation import ALONE, LEARNER_KEYS, TRUST_KEY

METRIC = {"rpm": ("success rate", "successes"), "rpmb": ("success rate", "successes"), "bw": ("evaluation return", "results")}
TASK_NAMES = {
    "rpm": "Robot Push Multi, reading A (RobotPushMulti-v0 / RobotPushMultiGoal-v0: success judged at the episode's end)",
    "rpmb": "Robot Push Multi, reading B (RobotPushMultiReach-v0 / RobotPushMultiReachGoal-v0: the episode ends at a goal)",
    "bw": "BipedalWalker-v3",
}
#: The Robot Push Multi tasks (both readings) and the scripted policies' results file's key for each.
RPM_TASKS = {"rpm": "A", "rpmb": "B"}
#: What the evaluations record of the ball (sb3_cair.envs.BALL_INFO_KEYS beyond is_success), as the report names it.
BALL_KEYS = {"ever_at_goal": "ever at a goal", "ball_off_table": "ball off the table", "steps_at_goal": "steps at a goal"}
#: The values a critic can hold on each task, from its rewards: Robot Push Multi's are 0 or -1 a step, so with gamma
#: 0.99 nothing outside [-100, 0] exists (a margin of 10 below and 5 above for the entropy bonus and noise, as issue 49
#: states the bar). BipedalWalker-v3 has no such bound: its critics are judged against SAC's on the same seed.
CRITIC_RANGE = {"rpm": (-110.0, 5.0), "rpmb": (-110.0, 5.0)}


@dataclass
class Run:
    task: str
    row: str
    seed: int
    steps: np.ndarray  # evaluation points (env steps)
    values: np.ndarray  # metric at each point (mean over evaluation episodes)
    returns: np.ndarray  # mean evaluation return at each point
    wall: np.ndarray  # training wall-clock at each point (s)
    wall_total: float
    command: list[str]
    code: str  # the sb3-cair commit the cell ran ("not recorded" for cells from before run.py kept it)
    finished: str
    budget: int  # env steps the cell trained for
    # Robot Push Multi: each BALL_KEYS value at each point (mean over episodes), where the cell's evaluations recorded it
    ball: dict[str, np.ndarray] = field(default_factory=dict)
    cost_total: float | None = None  # seconds of every sitting of the cell, the work a kill lost included
    load: float | None = None  # the machine's mean 1-minute load average while the cell's last sitting ran
    threads: int = 1  # torch threads of its training (the command's --num-threads)
    processors: tuple[str, ...] = ()  # the processors its sittings ran on, where cell.json recorded them
    trust: np.ndarray | None = None  # CAIR: the mean trust at each point (over episodes), where evaluations recorded it
    # CAIR: the metric of each learner's actor alone ("env", "teach") at each point, where evaluations recorded it
    alone: dict[str, np.ndarray] = field(default_factory=dict)
    # the learners' readings at each point (q_mean, ent_coef, teach_q_mean, teach_ent_coef), where recorded
    readings: dict[str, np.ndarray] = field(default_factory=dict)
    # the final evaluation (final_evaluation.json: benchmarks/final_eval.py or --final-eval-episodes), where made
    final: dict | None = None


def processors_of(record: dict) -> tuple[str, ...]:
    """The processors a cell's sittings ran on, in order, each once (its ``cell.json``: none before it kept them)."""
    named = [s.get("cpu") for s in record.get("sittings", [])] + [record.get("cpu")]
    return tuple(dict.fromkeys(cpu for cpu in named if cpu))


def _wall_clock(cell: Path, steps: np.ndarray) -> np.ndarray:
    """Training wall-clock (s) of the cell when it had taken ``steps``: the end of the episode during which it
    reached each, from its training Monitor files (a resumed cell's sittings joined, as run.py joins them)."""
    ends, times = (np.asarray(x) for x in monitor_timeline(cell))
    index = np.searchsorted(ends, steps)  # the episode during which the run reached that step
    return np.where(index < len(times), times[np.minimum(index, len(times) - 1)], np.nan)


def wall_at(run: Run, index: int) -> float:
    """The training wall-clock (s) at evaluation ``index``; at an evaluation after the last logged episode's end (the
    budget's, where the last episode was cut), the cell's whole wall-clock, an upper bound."""
    value = float(run.wall[index])
    return value if np.isfinite(value) else float(run.wall_total)


def final_of(cell: Path) -> dict | None:
    """A cell's final evaluation (``final_evaluation.json``: in its folder, or beside its model), if it has one."""
    found = [cell / "final_evaluation.json", *sorted(cell.glob("logs/*/*/final_evaluation.json"))]
    return next((json.loads(p.read_text()) for p in found if p.exists()), None)


def load_runs(results: Path) -> list[Run]:
    runs = []
    for marker in sorted(results.glob("*/*/seed_*/cell.json")):
        record = json.loads(marker.read_text())
        if record.get("status") != "done":
            continue
        cell = marker.parent
        evaluations = run_folders(cell)[-1] / "evaluations.npz"  # a resumed cell's last sitting has them all
        data = np.load(evaluations)
        task = record["row"]["task"]
        key = METRIC[task][1]
        values = data[key].mean(axis=1)
        steps = data["timesteps"]
        ball = {k: data[k].mean(axis=1) for k in BALL_KEYS if k in data}  # cells from before evaluations kept them: none
        trust = data[TRUST_KEY].mean(axis=1) if TRUST_KEY in data else None  # (evaluations, episodes), as the ball's
        alone = {who: data[f"{who}_{key}"].mean(axis=1) for who in ALONE if f"{who}_{key}" in data}
        readings = {k: np.asarray(data[k], dtype=float) for k in LEARNER_KEYS if k in data}
        runs.append(
            Run(task, record["row"]["name"], record["seed"], steps, values, data["results"].mean(axis=1),
                _wall_clock(cell, steps), record["wall_seconds"], record["command"],
                record.get("code", "not recorded"), record.get("finished", "?"),
                record.get("budget", {}).get("steps", int(steps[-1])), ball,
                sum(s["seconds"] or 0.0 for s in record.get("sittings", [])) or record["wall_seconds"],
                (record.get("load_average") or {}).get("mean"), threads_of(record["command"]), processors_of(record),
                trust, alone, readings, final_of(cell))
        )  # fmt: skip
    return runs


def chosen(run: Run, rows: list[str] | None) -> bool:
    """Whether a run is one of ``rows`` (names, or task/name), or there is no choice."""
    return rows is None or run.row in rows or f"{run.task}/{run.row}" in rows


def group(runs: list[Run], task: str) -> dict[str, list[Run]]:
    rows: dict[str, list[Run]] = {}
    for run in runs:
        if run.task == task:
            rows.setdefault(run.row, []).append(run)
    return rows


def aligned(runs: list[Run]) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation points every run has, and the runs' metric there (one row per run)."""
    n = min(len(r.steps) for r in runs)
    return runs[0].steps[:n], np.stack([r.values[:n] for r in runs])


FLOOR = Path(__file__).resolve().parent / "results" / "random_floor.json"


DEFAULT_FLOOR_SEEDS = (0, 1, 2)


def floor_key(schedule: str, reading: str, seeds: tuple[int, ...] | list[int] = DEFAULT_FLOOR_SEEDS) -> str:
    """The key of a floor in ``random_floor.json``: its schedule and reading, and its seeds where not 0-2."""
    seeds = sorted(seeds)
    suffix = "" if tuple(seeds) == DEFAULT_FLOOR_SEEDS else f", seeds {' '.join(map(str, seeds))}"
    return f"{schedule}, reading {reading}{suffix}"


def floor_command(seeds: tuple[int, ...] | list[int], *options: str) -> str:
    """The ``random_floor.py`` command that measures the floors of ``seeds`` (``--seeds`` only where not 0-2)."""
    seeds = sorted(seeds)
    given = [] if tuple(seeds) == DEFAULT_FLOOR_SEEDS else ["--seeds", *map(str, seeds)]
    return " ".join(["python benchmarks/random_floor.py", *given, *options])


def seeds_of(rows: dict[str, list[Run]]) -> list[int]:
    """Every seed any of ``rows`` has: the seed set whose evaluation resets its random floor is read on."""
    return sorted({r.seed for runs in rows.values() for r in runs})


def random_floor(
    task: str, schedule: str, seeds: tuple[int, ...] | list[int] = DEFAULT_FLOOR_SEEDS
) -> tuple[float, int] | None:
    """The random policy's success on a Robot Push Multi reading, on the evaluation resets of ``schedule`` (a
    profile of ``random_floor.py``: ``"long"``, ``"env-learning"``, ``"final"``) for ``seeds``, and over how many
    episodes; None where it was not measured (``python benchmarks/random_floor.py --seeds ...`` measures it)."""
    if task not in RPM_TASKS or not FLOOR.exists():
        return None
    found = json.loads(FLOOR.read_text())["floors"].get(floor_key(schedule, RPM_TASKS[task], seeds))
    return None if found is None else (float(found["success_rate"]), int(found["episodes"]))


def level(values: np.ndarray, window: int = 3) -> np.ndarray:
    """The mean of each ``window`` consecutive evaluations (a level a single lucky evaluation cannot reach); one value
    per window, so ``len(values) - window + 1`` of them (none for a shorter run)."""
    if len(values) < window:
        return np.array([])
    return np.convolve(values, np.ones(window) / window, mode="valid")


def level_reached_at(values: np.ndarray, threshold: float, window: int = 3) -> int | None:
    """The index of the last evaluation of the first ``window`` consecutive ones whose mean reaches ``threshold``
    (None if none does)."""
    reached = np.nonzero(level(np.asarray(values, dtype=float), window) >= threshold - 1e-9)[0]
    return int(reached[0]) + window - 1 if len(reached) else None


def first_level(run: Run, threshold: float, window: int = 3) -> int | None:
    """The step count of the last evaluation of the first ``window`` consecutive ones whose mean reaches
    ``threshold`` (None if none does)."""
    at = level_reached_at(run.values, threshold, window)
    return int(run.steps[at]) if at is not None else None


def held_values(run: Run, n: int, times: np.ndarray) -> np.ndarray:
    """The run's metric at each of ``times`` (s): its last evaluation by then, NaN before the first."""
    index = np.searchsorted(run.wall[:n], times, side="right") - 1
    return np.where(index >= 0, run.values[np.maximum(index, 0)], np.nan)
