"""
Run a benchmark profile: a matrix of (task, row = algorithm and teacher, seed) cells, each an rl-zoo3 training
run through ``sb3_cair.train`` with periodic evaluation, written under ``<results>/<profile>/``.

    python benchmarks/run.py quick                      # the whole matrix, 3 seeds (about two hours here)
    python benchmarks/run.py smoke --results /tmp/bench  # seconds; used by the tests
    python benchmarks/run.py quick --only rpm/cair-push rpm/sac --seeds 0 1

A finished cell (``cell.json`` with ``"status": "done"``) is never rerun; a cell left unfinished (interrupted)
is deleted and run again from scratch, so a profile can be completed over several sittings. Cells run in
parallel, up to ``--jobs`` (default: the number of cores), each with one torch thread. Every algorithm of a
task gets the same seeds, steps and evaluation schedule.

Then: ``python benchmarks/summarize.py <results>/<profile>``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from _common import code_version

HERE = Path(__file__).resolve().parent
DEFAULT_RESULTS = HERE / "results"


@dataclass(frozen=True)
class Row:
    """One line of the matrix: an algorithm (and teacher) on a task, as a zoo command."""

    task: str  # "rpm" or "bw"
    name: str
    algo: str
    env_id: str
    conf: str | None  # a shipped hyperparameter file by name, or None for the default
    params: tuple[str, ...] = ()  # hyperparameter overrides (zoo -params key:value), for settings of the ablation


# The CAIR rows run the shipped settings (hyperparams/cair.yml, chosen by the learner study, RESULTS.md section 7).
ROWS = [
    Row("rpm", "cair-push", "cair", "RobotPushMulti-v0", "cair"),
    Row("rpm", "cair-pg", "cair", "RobotPushMulti-v0", "cair_pg"),
    Row("rpm", "sac", "sac", "RobotPushMulti-v0", "sac"),
    Row("rpm", "td3", "td3", "RobotPushMulti-v0", "td3"),
    Row("rpm", "sac-her", "sac", "RobotPushMultiGoal-v0", "sac"),
    Row("rpm", "sac-her-6envs", "sac", "RobotPushMultiGoal-v0", "sac_her6"),
    Row("bw", "cair-seeable", "cair", "BipedalWalker-v3", "cair"),
    Row("bw", "sac", "sac", "BipedalWalker-v3", None),  # the zoo's tuned entry
    Row("bw", "td3", "td3", "BipedalWalker-v3", None),  # the zoo's tuned entry
]

# The paper's setting, as shipped before the learner study (hyperparams/cair_paper.yml; P+G without the pull).
PAPER_ROWS = [
    Row("rpm", "cair-push-paper", "cair", "RobotPushMulti-v0", "cair_paper"),
    Row("rpm", "cair-pg-paper", "cair", "RobotPushMulti-v0", "cair_pg", ("teach_bc_coef:0.0",)),
    Row("bw", "cair-seeable-paper", "cair", "BipedalWalker-v3", "cair_paper"),
]

NORMALIZE_OBS = "normalize:dict(norm_obs=True, norm_reward=False)"

# Settings of the learner study (the issue "CAIR learns faster than SAC, TD3 and HER"): the paper's setting with
# one option changed (the ones the study chose are now the shipped rows above: cair-push and cair-pg were
# cair-push-bc and cair-pg-bc, cair-seeable was cair-seeable-nosde). Not in the quick profile's default rows; run
# them into its folder with --only, so that they sit beside its baselines (same seeds, steps, evaluations):
#   python benchmarks/run.py quick --only bw/cair-seeable-qfilter bw/cair-seeable-bc
ABLATION_ROWS = [
    Row("bw", "cair-seeable-qfilter", "cair", "BipedalWalker-v3", "cair_paper", ("trust_filter:'q'",)),
    Row("bw", "cair-seeable-bc", "cair", "BipedalWalker-v3", "cair_paper", ("teach_bc_coef:0.4",)),
    Row("rpm", "cair-push-entauto", "cair", "RobotPushMulti-v0", "cair_paper", ("teach_ent_coef:'auto'",)),
    Row("rpm", "cair-push-qfilter", "cair", "RobotPushMulti-v0", "cair_paper", ("trust_filter:'q'",)),
    Row("rpm", "cair-pg-entauto", "cair", "RobotPushMulti-v0", "cair_pg", ("teach_bc_coef:0.0", "teach_ent_coef:'auto'")),
    # The diagnosis of cair-pg (then cair-pg-bc; seed 0) found Teach's actor alone better than the blend (Env's
    # actor has learned nothing at 20k steps and pulls the blend away): the same with full trust allowed.
    Row("rpm", "cair-pg-bc-kappa1", "cair", "RobotPushMulti-v0", "cair_pg", ("kappa:1.0",)),
    # Observations normalized (VecNormalize, rewards left alone), as the zoo's Fetch entries do: for every row alike.
    *[
        Row("rpm", f"{name}-norm", algo, env_id, conf, (NORMALIZE_OBS,))
        for name, algo, env_id, conf in [
            ("cair-push", "cair", "RobotPushMulti-v0", "cair"),
            ("cair-pg", "cair", "RobotPushMulti-v0", "cair_pg"),
            ("sac", "sac", "RobotPushMulti-v0", "sac"),
            ("td3", "td3", "RobotPushMulti-v0", "td3"),
            ("sac-her", "sac", "RobotPushMultiGoal-v0", "sac"),
            ("sac-her-6envs", "sac", "RobotPushMultiGoal-v0", "sac_her6"),
        ]
    ],
]


# Imperfect teachers on BipedalWalker-v3 (the issue "Nothing lost, nothing broken"): the shipped CAIR entry with
# the seeable teacher wrapped in NoisyFeedback (a share of the signals flipped) or SparseFeedback (feedback on a
# share of the steps). The teacher's rule itself is unchanged.
def _seeable_with(modifier: str, **kwargs: float) -> str:
    wrapper = ["sb3_cair.teachers.SeeableTeacher", {f"sb3_cair.teachers.{modifier}": kwargs}]
    return f"env_wrapper:{wrapper!r}"


NOISE_ROWS = [
    Row("bw", f"cair-seeable-{label}{int(p * 100)}", "cair", "BipedalWalker-v3", "cair",
        (_seeable_with(modifier, **{arg: p}),))
    for label, modifier, arg, shares in [("flip", "NoisyFeedback", "flip_prob", (0.1, 0.2, 0.3)),
                                        ("sparse", "SparseFeedback", "prob", (0.3, 0.1))]
    for p in shares
]  # fmt: skip

# The learner study's confirmation (seeds 3-5): the shipped CAIR rows and every baseline.
CONFIRM_ROWS = [
    *["bw/cair-seeable", "bw/sac", "bw/td3"],
    *["rpm/cair-pg", "rpm/sac", "rpm/td3", "rpm/sac-her", "rpm/sac-her-6envs", "rpm/cair-push"],
]


@dataclass(frozen=True)
class Budget:
    steps: int
    eval_freq: int
    eval_episodes: int


PROFILES: dict[str, dict] = {
    # Seconds: two rows, one seed, a few hundred steps (no learning to speak of; it checks the pipeline).
    "smoke": {
        "seeds": [0],
        "rows": ["rpm/cair-push", "rpm/sac"],
        "budgets": {"rpm": Budget(400, 200, 2), "bw": Budget(400, 200, 1)},
        "params": ["learning_starts:100", "batch_size:64"],
    },
    # The whole matrix (the shipped CAIR rows, the paper's setting, the baselines) at 3 seeds: about three hours on
    # a 2-core machine.
    "quick": {
        "seeds": [0, 1, 2],
        "rows": [f"{r.task}/{r.name}" for r in ROWS + PAPER_ROWS],
        "budgets": {"rpm": Budget(20_000, 2_000, 10), "bw": Budget(30_000, 3_000, 5)},
        "params": [],
    },
    # The learner study's confirmation: the chosen CAIR settings against the baselines on seeds 3-5, which chose
    # nothing (the ablation used seeds 0-2). Quick budget; all rows timed in the same session, two cells at a
    # time, so that per-wall-clock comparisons hold. The CAIR rows are the ablation rows the study chose.
    "confirm": {
        "seeds": [3, 4, 5],
        "rows": CONFIRM_ROWS,
        "budgets": {"rpm": Budget(20_000, 2_000, 10), "bw": Budget(30_000, 3_000, 5)},
        "params": [],
    },
    # CAIR with imperfect teachers against SAC (NOISE_ROWS), in the quick profile's folder: its cair-seeable
    # (no noise) and sac cells of the same seeds are reused, not rerun.
    "noise": {
        "seeds": [0, 1, 2],
        "rows": ["bw/cair-seeable", "bw/sac", *[f"{r.task}/{r.name}" for r in NOISE_ROWS]],
        "budgets": {"bw": Budget(30_000, 3_000, 5)},
        "params": [],
        "folder": "quick",
    },
    # Paper-scale: 10 seeds, the zoo's budgets (for a bigger machine or a GPU).
    "paper": {
        "seeds": list(range(10)),
        "rows": [f"{r.task}/{r.name}" for r in ROWS],
        "budgets": {"rpm": Budget(200_000, 5_000, 20), "bw": Budget(500_000, 10_000, 10)},
        "params": [],
    },
}


@dataclass
class Cell:
    row: Row
    seed: int
    budget: Budget
    params: list[str]
    folder: Path

    @property
    def label(self) -> str:
        return f"{self.row.task}/{self.row.name}/seed_{self.seed}"

    def command(self) -> list[str]:
        cmd = [
            sys.executable, "-m", "sb3_cair.train", "--algo", self.row.algo, "--env", self.row.env_id,
            "-n", str(self.budget.steps), "--eval-freq", str(self.budget.eval_freq),
            "--eval-episodes", str(self.budget.eval_episodes), "--n-eval-envs", "1", "--seed", str(self.seed),
            "-f", "logs", "--num-threads", "1", "--verbose", "0",  # run in the cell's folder
        ]  # fmt: skip
        if self.row.conf:
            cmd += ["-conf", self.row.conf]
        params = [*self.row.params, *self.params]
        if params:
            cmd += ["-params", *params]
        return cmd

    def portable_command(self) -> list[str]:
        """The command as recorded: ``python`` for this machine's interpreter, every path relative to the cell."""
        return ["python", *self.command()[1:]]

    def is_done(self) -> bool:
        marker = self.folder / "cell.json"
        return marker.exists() and json.loads(marker.read_text()).get("status") == "done"

    def steps_done(self) -> int:
        """Env steps so far, from the training Monitor files (all envs of the run)."""
        total = 0
        for monitor in self.folder.glob("logs/*/*/*.monitor.csv"):
            with open(monitor) as f:
                lines = f.readlines()[2:]
            total += sum(int(float(line.split(",")[1])) for line in lines if line.count(",") >= 2)
        return total


def make_cells(profile: str, results: Path, only: list[str] | None, seeds: list[int] | None) -> list[Cell]:
    spec = PROFILES[profile]
    rows = {f"{r.task}/{r.name}": r for r in ROWS + PAPER_ROWS + ABLATION_ROWS + NOISE_ROWS}
    selected = only or spec["rows"]
    unknown = [name for name in selected if name not in rows]
    if unknown:
        raise SystemExit(f"unknown rows {unknown}; known: {sorted(rows)}")
    cells = []
    for seed in seeds if seeds is not None else spec["seeds"]:
        for name in selected:
            row = rows[name]
            folder = results / spec.get("folder", profile) / row.task / row.name / f"seed_{seed}"
            cells.append(Cell(row, seed, spec["budgets"][row.task], spec["params"], folder))
    return cells


def start(cell: Cell) -> subprocess.Popen:
    if cell.folder.exists():  # an unfinished earlier attempt: start clean
        shutil.rmtree(cell.folder)
    cell.folder.mkdir(parents=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    code = code_version()  # the code the cell is about to import
    (cell.folder / "cell.json").write_text(json.dumps({"status": "running", "command": cell.portable_command()}, indent=1))
    with open(cell.folder / "train.log", "w") as log:  # the child keeps its own handle
        process = subprocess.Popen(cell.command(), stdout=log, stderr=subprocess.STDOUT, env=env, cwd=cell.folder)
    process.started = time.time()  # type: ignore[attr-defined]
    process.code = code  # type: ignore[attr-defined]
    return process


def finish(cell: Cell, process: subprocess.Popen) -> bool:
    elapsed = time.time() - process.started  # type: ignore[attr-defined]
    ok = process.returncode == 0 and any(cell.folder.glob("logs/*/*/evaluations.npz"))
    # Portable records: the zoo writes the interpreter's absolute path into command.txt; cells from several
    # machines merge and read the same with the Python version instead (recorded below).
    # The same for the shipped hyperparameter file's absolute path in the zoo's args.yml: relative to the project.
    root = str(HERE.parent) + os.sep
    for recorded in [*cell.folder.glob("logs/*/*/*/command.txt"), *cell.folder.glob("logs/*/*/*/args.yml")]:
        recorded.write_text(recorded.read_text().replace(sys.executable, "python").replace(root, ""))
    record = {
        "status": "done" if ok else "failed",
        "returncode": process.returncode,
        "command": cell.portable_command(),
        "python": platform.python_version(),
        "wall_seconds": round(elapsed, 1),
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
        "row": cell.row.__dict__,
        "seed": cell.seed,
        "budget": cell.budget.__dict__,
        "code": process.code,  # type: ignore[attr-defined]
    }
    (cell.folder / "cell.json").write_text(json.dumps(record, indent=1))
    return ok


def fmt_time(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def progress(running: dict[int, tuple[Cell, subprocess.Popen]], pending: list[Cell], done: int, total: int, t0: float) -> str:
    lines = [f"[{fmt_time(time.time() - t0)}] cells done {done}/{total}, running {len(running)}, waiting {len(pending)}"]
    rates = []
    for cell, process in running.values():
        steps, elapsed = cell.steps_done(), time.time() - process.started  # type: ignore[attr-defined]
        rate = steps / elapsed if elapsed > 0 else 0.0
        rates.append(rate)
        left = (cell.budget.steps - steps) / rate if rate > 0 else float("nan")
        eta = fmt_time(left) if left == left else "?"
        lines.append(
            f"    {cell.label:32s} {steps:>8,}/{cell.budget.steps:,} steps "
            f"({100 * steps / cell.budget.steps:3.0f}%), {fmt_time(elapsed)}, ~{eta} left"
        )
    if rates and pending:
        mean_rate = max(sum(rates) / len(rates), 1e-9)
        queued = sum(c.budget.steps for c in pending) / mean_rate / max(len(running), 1)
        lines.append(f"    queue: ~{fmt_time(queued)} more at the current speed")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("profile", choices=sorted(PROFILES))
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--only", nargs="+", help="rows to run, e.g. rpm/cair-push bw/sac")
    parser.add_argument("--seeds", nargs="+", type=int)
    parser.add_argument("--progress-every", type=float, default=30.0, help="seconds between progress lines")
    parser.add_argument("--dry-run", action="store_true", help="print the cells' commands and exit")
    args = parser.parse_args(argv)

    cells = make_cells(args.profile, args.results, args.only, args.seeds)
    if args.dry_run:
        for cell in cells:
            print(("[done] " if cell.is_done() else "") + " ".join(cell.command()))
        return 0
    pending = [c for c in cells if not c.is_done()]
    done, failed = len(cells) - len(pending), []
    print(f"profile {args.profile}: {len(cells)} cells, {done} already done, {len(pending)} to run, {args.jobs} at a time")
    running: dict[int, tuple[Cell, subprocess.Popen]] = {}
    t0 = last_report = time.time()
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        _loop(args, cells, pending, running, failed, t0, last_report, done)
    except KeyboardInterrupt:
        for cell, process in running.values():
            process.terminate()
            process.wait()
            print(f"stopped {cell.label} (it will be rerun from scratch next time)")
        return 130
    return 1 if failed else 0


def _loop(args, cells, pending, running, failed, t0, last_report, done) -> None:
    while pending or running:
        while pending and len(running) < args.jobs:
            cell = pending.pop(0)
            process = start(cell)
            running[process.pid] = (cell, process)
            print(f"start  {cell.label}")
        time.sleep(1.0)
        for pid, (cell, process) in list(running.items()):
            if process.poll() is not None:
                del running[pid]
                if finish(cell, process):
                    done += 1
                    print(f"done   {cell.label} in {fmt_time(time.time() - process.started)}")  # type: ignore[attr-defined]
                else:
                    failed.append(cell.label)
                    print(f"FAILED {cell.label} (rc {process.returncode}); see {cell.folder / 'train.log'}")
        if time.time() - last_report >= args.progress_every and running:
            print(progress(running, pending, done, len(cells), t0), flush=True)
            last_report = time.time()
    print(f"finished: {done}/{len(cells)} cells done" + (f", failed: {failed}" if failed else ""))


if __name__ == "__main__":
    sys.exit(main())
