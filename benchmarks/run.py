"""
Run a benchmark profile: a matrix of (task, row = algorithm and teacher, seed) cells, each an rl-zoo3 training
run through ``sb3_cair.train`` with periodic evaluation, written under ``<results>/<profile>/``.

    python benchmarks/run.py quick                      # the whole matrix, 3 seeds (about two hours here)
    python benchmarks/run.py smoke --results /tmp/bench  # seconds; used by the tests
    python benchmarks/run.py quick --only rpm/cair-push rpm/sac --seeds 0 1

A finished cell (``cell.json`` with ``"status": "done"``) is never rerun, so a profile can be completed over several
sittings. A cell left unfinished (interrupted) resumes from its last checkpoint where its profile takes them (the
long ones: every 10,000 steps, with ``sb3_cair.train --exact-resume``, so that the resumed cell makes the same
evaluations as one that ran through); otherwise, or without a checkpoint yet, it is deleted and run again from
scratch. A done cell's checkpoints are deleted (they hold the replay buffers: hundreds of MB). Cells run in
parallel, up to ``--jobs`` (default: the number of cores), each with one torch thread. Every algorithm of a
task gets the same seeds, steps and evaluation schedule.

On a Ray cluster (``pip install -e ".[cluster]"`` on every node), the same cells as Ray tasks, one CPU each:

    python benchmarks/run.py quick --backend ray --address auto      # the cluster this machine belongs to
    python benchmarks/run.py quick --backend ray --address ray://head:10001 --gpus-per-cell 0.25

A cell's files come back to this machine's results folder (or, with ``--shared-results``, workers write them
into a folder every node sees at the same path); resuming, progress and the report are as with the local backend.
A cell lost with its worker or node is rerun (``--retries``); a killed driver leaves its cells unfinished, to be
rerun when it is started again. Ray runs workers at niceness 15: a cell records its niceness in ``cell.json``
(start the nodes with ``RAY_worker_niceness=0`` for cells at normal priority on machines shared with other work).

In a sitting of limited length (a session, a cluster allocation), ``--time-limit 2h30m`` starts only the cells
that should finish in time, by the seconds per step of the same row's finished cells (the slowest one, in this
profile's folder if it has any, else in another profile's); a cell with no finished cell to go by is started.
Cells already running are never stopped; those not started are listed and left for the next sitting.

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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from _common import code_version

HERE = Path(__file__).resolve().parent
DEFAULT_RESULTS = HERE / "results"


@dataclass(frozen=True)
class Row:
    """One line of the matrix: an algorithm (and teacher) on a task, as a zoo command."""

    task: str  # "rpm" (Robot Push Multi, reading A), "rpmb" (reading B) or "bw"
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

# Reading B of Robot Push Multi (the issue "Robot Push Multi as the paper may have run it"): the episode ends when the
# ball reaches a goal (RobotPushMultiReach*-v0); every row of reading A, plus CAIR with the goal-push teacher, a
# person's rule beyond the paper (hyperparams/cair_goalpush.yml). Task key "rpmb": its own reading, its own rows.
READING_B_ROWS = [
    Row("rpmb", "cair-push", "cair", "RobotPushMultiReach-v0", "cair"),
    Row("rpmb", "cair-pg", "cair", "RobotPushMultiReach-v0", "cair_pg"),
    Row("rpmb", "cair-goalpush", "cair", "RobotPushMultiReach-v0", "cair_goalpush"),
    Row("rpmb", "sac", "sac", "RobotPushMultiReach-v0", "sac"),
    Row("rpmb", "td3", "td3", "RobotPushMultiReach-v0", "td3"),
    Row("rpmb", "sac-her", "sac", "RobotPushMultiReachGoal-v0", "sac"),
    Row("rpmb", "sac-her-6envs", "sac", "RobotPushMultiReachGoal-v0", "sac_her6"),
]
# The goal-push teacher on reading A, beside the rows of reading A's quick and long profiles.
GOALPUSH_A_ROW = Row("rpm", "cair-goalpush", "cair", "RobotPushMulti-v0", "cair_goalpush")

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

# The paper's Figure 2a (the issue "DQN-TAMER and Deep TAMER on a discretized Robot Push Multi"): Robot Push Multi
# with discrete actions (RobotPushMultiDiscrete-v0, 17 actions), plain DQN, DQN-TAMER with the perfect oracle at a
# person's rate (10% of the steps), on every step ("TAMER Superhuman") and with P+G, and Deep TAMER with the oracle.
# Same task key as the continuous rows (same budget, evaluations, seeds), so CAIR's rows sit beside them.
TAMER_ROWS = [
    Row("rpm", "dqn", "dqn", "RobotPushMultiDiscrete-v0", "dqn"),
    Row("rpm", "dqn-tamer", "dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer"),
    Row("rpm", "dqn-tamer-superhuman", "dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer_superhuman"),
    Row("rpm", "dqn-tamer-pg", "dqn_tamer", "RobotPushMultiDiscrete-v0", "dqn_tamer_pg"),
    Row("rpm", "deep-tamer", "deep_tamer", "RobotPushMultiDiscrete-v0", "deep_tamer"),
]

# The same on reading B (RobotPushMultiReachDiscrete-v0), and DQN-TAMER / Deep TAMER with the three options beyond
# the paper (sb3_cair.tamer: H's inputs standardized, H on Q's scale, H acting from the first step; Deep TAMER has
# no Q, so not the second).
TAMER_OPTIONS = ("h_standardize_inputs:True", "h_scale:'q'", "h_from_start:True")
READING_B_TAMER_ROWS = [
    *[Row("rpmb", r.name, r.algo, "RobotPushMultiReachDiscrete-v0", r.conf) for r in TAMER_ROWS],
    *[Row("rpmb", f"{r.name}-options", r.algo, "RobotPushMultiReachDiscrete-v0", r.conf,
          TAMER_OPTIONS if r.algo == "dqn_tamer" else (TAMER_OPTIONS[0], TAMER_OPTIONS[2]))
      for r in TAMER_ROWS if r.algo != "dqn"],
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
    checkpoint_every: int | None = None  # env steps between restart points (a multiple of eval_freq); None: none

    def __post_init__(self) -> None:
        if self.checkpoint_every is not None and self.checkpoint_every % self.eval_freq:
            raise ValueError(f"checkpoint_every ({self.checkpoint_every}) must be a multiple of eval_freq ({self.eval_freq})")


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
    # DQN-TAMER and Deep TAMER beside CAIR (push and P+G), in the quick profile's folder: its CAIR cells of the same
    # seeds are reused, not rerun.
    "tamer": {
        "seeds": [0, 1, 2],
        "rows": ["rpm/cair-push", "rpm/cair-pg", *[f"{r.task}/{r.name}" for r in TAMER_ROWS]],
        "budgets": {"rpm": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # Long enough to test the headline (Robot Push Multi at 50% success in about 25 minutes) and "CAIR is overtaken
    # later on BipedalWalker": 100,000 steps, the shipped CAIR rows and every baseline, 3 seeds. About 22 CPU-hours
    # (scaled from quick's cells: RPM CAIR ~85 min a cell, SAC ~45, BW CAIR ~55), so 11 h on two cores.
    "long": {
        "seeds": [0, 1, 2],
        "rows": [f"{r.task}/{r.name}" for r in ROWS],
        "budgets": {"rpm": Budget(100_000, 5_000, 20, 10_000), "bw": Budget(100_000, 5_000, 5, 10_000)},
        "params": [],
    },
    # Both readings of Robot Push Multi at the quick budget (20,000 steps): reading B's rows (task "rpmb") and the
    # goal-push teacher on reading A, in the quick profile's folder beside reading A's rows of the same seeds and
    # budget. Reading B's seeds first, so that a sitting cut short has whole seeds of it.
    "quick-reach": {
        "seeds": [0, 1, 2],
        "rows": [*[f"{r.task}/{r.name}" for r in READING_B_ROWS], f"rpm/{GOALPUSH_A_ROW.name}"],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10), "rpm": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # DQN-TAMER and Deep TAMER on reading B, with and without the options, beside CAIR's reading-B cells of the same
    # seeds (quick-reach's, in the same folder, reused).
    "tamer-reach": {
        "seeds": [0, 1, 2],
        "rows": ["rpmb/cair-push", "rpmb/cair-pg", *[f"{r.task}/{r.name}" for r in READING_B_TAMER_ROWS]],
        "budgets": {"rpmb": Budget(20_000, 2_000, 10)},
        "params": [],
        "folder": "quick",
    },
    # The same at the long budget (100,000 steps, evaluation every 5,000 over 20 episodes), in the long profile's
    # folder beside reading A's rows.
    "long-reach": {
        "seeds": [0, 1, 2],
        "rows": [*[f"{r.task}/{r.name}" for r in READING_B_ROWS], f"rpm/{GOALPUSH_A_ROW.name}"],
        "budgets": {"rpmb": Budget(100_000, 5_000, 20, 10_000), "rpm": Budget(100_000, 5_000, 20, 10_000)},
        "params": [],
        "folder": "long",
    },
    # Paper-scale: 10 seeds, the zoo's budgets (for a bigger machine or a GPU).
    "paper": {
        "seeds": list(range(10)),
        "rows": [f"{r.task}/{r.name}" for r in ROWS],
        "budgets": {"rpm": Budget(200_000, 5_000, 20, 20_000), "bw": Budget(500_000, 10_000, 10, 20_000)},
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

    def command(self, resume_from: str | None = None) -> list[str]:
        """The cell's zoo command; ``resume_from``: a checkpoint (relative to the cell's folder) to go on from."""
        cmd = [
            sys.executable, "-m", "sb3_cair.train", "--algo", self.row.algo, "--env", self.row.env_id,
            "-n", str(self.budget.steps), "--eval-freq", str(self.budget.eval_freq),
            "--eval-episodes", str(self.budget.eval_episodes), "--n-eval-envs", "1", "--seed", str(self.seed),
            "-f", "logs", "--num-threads", "1", "--verbose", "0",  # run in the cell's folder
        ]  # fmt: skip
        if self.row.conf:
            cmd += ["-conf", self.row.conf]
        if self.budget.checkpoint_every:
            cmd += ["--save-freq", str(self.budget.checkpoint_every), "--save-replay-buffer", "--exact-resume",
                    "--keep-checkpoints", "1"]  # fmt: skip
            if resume_from is not None:
                cmd += ["--trained-agent", resume_from]
        params = [*self.row.params, *self.params]
        if params:
            cmd += ["-params", *params]
        return cmd

    def portable_command(self) -> list[str]:
        """The command as first run (``python`` for this machine's interpreter, paths relative to the cell)."""
        return ["python", *self.command()[1:]]

    def resume_point(self) -> tuple[str, int] | None:
        """The latest checkpoint an unfinished attempt of this cell left (path relative to the cell, steps), if it
        takes checkpoints and has one."""
        if not self.budget.checkpoint_every or not (self.folder / "cell.json").exists() or self.is_done():
            return None
        best = None
        for manifest in self.folder.glob("logs/*/*/rl_model_latest.json"):
            try:
                record = json.loads(manifest.read_text())
                model = manifest.parent / record["model"]
                steps = int(record["num_timesteps"])
            except (ValueError, KeyError, TypeError):
                continue  # a manifest cut by a kill mid-write cannot happen (atomic), but a foreign file can
            if model.exists() and (best is None or steps > best[1]):
                best = (str(model.relative_to(self.folder)), steps)
        return best

    def is_done(self) -> bool:
        marker = self.folder / "cell.json"
        return marker.exists() and json.loads(marker.read_text()).get("status") == "done"

    def prepare(self, backend: str) -> str | None:
        """
        The cell's folder with a "running" marker: an unfinished earlier attempt goes on from its last checkpoint
        (which is returned, for ``command``), or, with none, is deleted and the cell starts clean.
        """
        point = self.resume_point()
        sittings: list[dict] = []
        if point is None:
            if self.folder.exists():
                shutil.rmtree(self.folder)
            self.folder.mkdir(parents=True)
        else:
            earlier = json.loads((self.folder / "cell.json").read_text())
            sittings = [*earlier.get("sittings", []), {"until": "killed", "seconds": sitting_seconds(self.folder)}]
        marker = {"status": "running", "backend": backend, "command": self.portable_command(),
                  "resumed_from_steps": point[1] if point else None, "sittings": sittings}  # fmt: skip
        (self.folder / "cell.json").write_text(json.dumps(marker, indent=1))
        return point[0] if point else None

    def record(self, outcome: dict) -> bool:
        """Write the cell's ``cell.json`` from what running it gave (see ``execute``); True if it is done. A resumed
        cell's ``wall_seconds`` is its training's (the sittings' up to the checkpoint they went on from, and the
        last one's); ``sittings`` has every sitting's seconds, the work lost after a checkpoint included."""
        ok = outcome["returncode"] == 0 and any(self.folder.glob("logs/*/*/evaluations.npz"))
        marker = json.loads((self.folder / "cell.json").read_text()) if (self.folder / "cell.json").exists() else {}
        sittings = [*marker.get("sittings", []), {"until": "done" if ok else "failed",
                                                  "seconds": outcome.get("wall_seconds")}]  # fmt: skip
        if ok:
            clean_checkpoints(self.folder)
        resumed = len(sittings) > 1
        if resumed and outcome.get("wall_seconds") is not None:
            outcome = {**outcome, "wall_seconds": round(training_seconds(self.folder), 1)}
        record = {
            "status": "done" if ok else "failed",
            **outcome,
            **({"sittings": sittings} if resumed else {}),
            "command": self.portable_command(),
            "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
            "row": self.row.__dict__,
            "seed": self.seed,
            "budget": self.budget.__dict__,
        }
        (self.folder / "cell.json").write_text(json.dumps(record, indent=1))
        return ok


def make_cells(profile: str, results: Path, only: list[str] | None, seeds: list[int] | None) -> list[Cell]:
    spec = PROFILES[profile]
    known = [*ROWS, *PAPER_ROWS, *ABLATION_ROWS, *NOISE_ROWS, *TAMER_ROWS, *READING_B_ROWS, *READING_B_TAMER_ROWS,
             GOALPUSH_A_ROW]  # fmt: skip
    rows = {f"{r.task}/{r.name}": r for r in known}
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


def parse_duration(text: str) -> float:
    """Seconds in ``"5400"``, ``"90m"``, ``"2h"``, ``"2h30m"`` or ``"1.5h"``."""
    import re

    match = re.fullmatch(r"\s*(?:(\d+(?:\.\d+)?)h)?\s*(?:(\d+(?:\.\d+)?)m)?\s*(?:(\d+(?:\.\d+)?)s?)?\s*", text)
    if not text.strip() or match is None:
        raise ValueError(f"a duration like 5400, 90m, 2h or 2h30m, got {text!r}")
    hours, minutes, seconds = (float(group) if group else 0.0 for group in match.groups())
    return 3600 * hours + 60 * minutes + seconds


def estimate_seconds(cell: Cell, results: Path) -> float | None:
    """
    How long ``cell`` should take: its budget times the seconds per env step of the slowest finished cell of the
    same row (task and name) in this profile's folder, or, if it has none, in any other profile's folder under
    ``results``; None when no such cell has finished.
    """
    profile_folder = cell.folder.parents[2]
    rates: dict[bool, list[float]] = {True: [], False: []}  # same profile folder?
    for marker in results.glob(f"*/{cell.row.task}/{cell.row.name}/seed_*/cell.json"):
        try:
            record = json.loads(marker.read_text())
            if record.get("status") == "done":
                rates[marker.parents[3] == profile_folder].append(record["wall_seconds"] / record["budget"]["steps"])
        except (ValueError, KeyError, TypeError, ZeroDivisionError):
            continue  # a marker from before cells recorded their budget, or not one of ours
    chosen = rates[True] or rates[False]
    return max(chosen) * cell.budget.steps if chosen else None


# What runs a cell, on this machine or on a Ray worker. Self-contained (standard library only, no globals of this
# file): a Ray task carries these functions to workers that have sb3-cair installed but not this script.
def steps_done(folder: Path) -> int:
    """Env steps so far, from the training Monitor files (all envs of the run, its sittings joined)."""
    steps, _ = monitor_timeline(folder)
    return steps[-1] if steps else 0


def _run_folders(folder: Path) -> list[Path]:
    """The zoo run folders of a cell (``logs/<algo>/<env>_<n>``), in the order they ran: one per sitting."""

    def index(path: Path) -> int:
        tail = path.name.rsplit("_", 1)[-1]
        return int(tail) if tail.isdigit() else 0

    return sorted((p for p in folder.glob("logs/*/*") if p.is_dir() and any(p.glob("*.monitor.csv"))), key=index)


def _resumed_from(run_folder: Path) -> int:
    """The step count a run folder's run went on from (its ``--trained-agent`` checkpoint), 0 if it started fresh."""
    import re

    for args in run_folder.glob("*/args.yml"):
        match = re.search(r"rl_model_(\d+)_steps\.zip", args.read_text())
        if match:
            return int(match.group(1))
    return 0


def _monitor_rows(run_folder: Path) -> tuple[list[list[str]], int]:
    """A run folder's first training Monitor file's episode rows (r, l, t, ...) and how many envs wrote one."""
    monitors = sorted(run_folder.glob("*.monitor.csv"))
    with open(monitors[0]) as f:
        return [line.split(",") for line in f.readlines()[2:] if line.count(",") >= 2], len(monitors)


def monitor_timeline(folder: Path) -> tuple[list[int], list[float]]:
    """
    Env steps (all envs) and training seconds at the end of each training episode of a cell, its sittings joined:
    a resumed sitting's episodes follow the checkpoint it went on from (the earlier sitting's later episodes are
    dropped), its seconds shifted by the earlier sittings' time to that checkpoint.
    """
    steps: list[int] = []
    times: list[float] = []
    for run in _run_folders(folder):
        start = _resumed_from(run)
        keep = sum(1 for s in steps if s <= start)
        offset = times[keep - 1] if keep else 0.0
        steps, times = steps[:keep], times[:keep]
        rows, n_envs = _monitor_rows(run)
        total = start
        for row in rows:
            total += int(float(row[1])) * n_envs  # all envs step together
            steps.append(total)
            times.append(offset + float(row[2]))
    return steps, times


def training_seconds(folder: Path) -> float:
    """A cell's training time, its sittings joined (see ``monitor_timeline``): the time at its last episode."""
    _, times = monitor_timeline(folder)
    return times[-1] if times else 0.0


def sitting_seconds(folder: Path) -> float:
    """How long the last sitting of a cell ran before it stopped: its training Monitor's last time."""
    runs = _run_folders(folder)
    rows = _monitor_rows(runs[-1])[0] if runs else []
    return float(rows[-1][2]) if rows else 0.0


def clean_checkpoints(folder: Path) -> None:
    """Delete a finished cell's checkpoints and final replay buffer (git ignores them; they are hundreds of MB)."""
    for path in [*folder.glob("logs/*/*/rl_model_*"), *folder.glob("logs/*/*/replay_buffer.pkl")]:
        path.unlink(missing_ok=True)


def make_portable(folder: Path, roots: list[str]) -> None:
    """
    Portable records: the zoo writes the interpreter's absolute path into command.txt and the shipped hyperparameter
    file's absolute path into args.yml; cells from several machines merge and read the same with ``python`` for the
    one (its version is in cell.json) and paths relative to the project (or the installed package's folder).
    """
    for recorded in [*folder.glob("logs/*/*/*/command.txt"), *folder.glob("logs/*/*/*/args.yml")]:
        text = recorded.read_text().replace(sys.executable, "python")
        for root in roots:
            text = text.replace(root.rstrip(os.sep) + os.sep, "")
        recorded.write_text(text)


def installed_code_version() -> str:
    """The sb3-cair this interpreter imports: its git commit (``+changes`` if ``sb3_cair/`` differs from it) when it
    is a checkout, else the package version."""
    package = installed_package_folder()
    if package is None:
        return "?"
    git = ["git", "-C", str(package.parent)]
    try:
        commit = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False)
        changed = subprocess.run([*git, "status", "--porcelain", "--", "sb3_cair"], capture_output=True, text=True,
                                 check=False)  # fmt: skip
    except OSError:
        commit = None
    if commit is not None and commit.returncode == 0 and commit.stdout.strip():
        return commit.stdout.strip() + ("+changes" if changed.stdout.strip() else "")
    return "sb3-cair " + (package / "version.txt").read_text().strip()


def _die_with_parent() -> None:
    """In the child, before it runs: ask Linux to kill it when its parent dies (a killed Ray worker leaves no orphan
    training run behind)."""
    try:
        import ctypes
        import signal as signal_module

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal_module.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def launch(args: list[str], folder: Path, kill_with_parent: bool = False) -> subprocess.Popen:
    """Start ``python <args>`` (this interpreter) in ``folder``, one thread, output to ``folder/train.log``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with open(folder / "train.log", "w") as log:  # the child keeps its own handle
        return subprocess.Popen([sys.executable, *args], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=folder,
                                preexec_fn=_die_with_parent if kill_with_parent else None)  # fmt: skip


def start(cell: Cell) -> subprocess.Popen:
    resume_from = cell.prepare("local")
    code = code_version()  # the code the cell is about to import
    process = launch(cell.command(resume_from)[1:], cell.folder)
    process.started = time.time()  # type: ignore[attr-defined]
    process.code = code  # type: ignore[attr-defined]
    return process


def finish(cell: Cell, process: subprocess.Popen) -> bool:
    elapsed = time.time() - process.started  # type: ignore[attr-defined]
    make_portable(cell.folder, [str(HERE.parent)])
    outcome = {
        "backend": "local",
        "returncode": process.returncode,
        "python": platform.python_version(),
        "wall_seconds": round(elapsed, 1),
        "code": process.code,  # type: ignore[attr-defined]
        "niceness": os.nice(0),
    }
    return cell.record(outcome)


def fmt_time(seconds: float) -> str:
    seconds = round(seconds)
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else f"{seconds // 60}m{seconds % 60:02d}s"


def progress(running: list[tuple[Cell, int, float]], waiting: int, queued_steps: int, done: int, total: int, t0: float) -> str:
    """A progress report: cells done, each running cell's (cell, steps so far, seconds so far), and an ETA."""
    lines = [f"[{fmt_time(time.time() - t0)}] cells done {done}/{total}, running {len(running)}, waiting {waiting}"]
    rates = []
    for cell, steps, elapsed in running:
        rate = steps / elapsed if elapsed > 0 else 0.0
        rates.append(rate)
        left = (cell.budget.steps - steps) / rate if rate > 0 else float("nan")
        eta = fmt_time(left) if left == left else "?"
        lines.append(
            f"    {cell.label:32s} {steps:>8,}/{cell.budget.steps:,} steps "
            f"({100 * steps / cell.budget.steps:3.0f}%), {fmt_time(elapsed)}, ~{eta} left"
        )
    if rates and waiting and any(rates):
        mean_rate = max(sum(rates) / len(rates), 1e-9)
        queued = queued_steps / mean_rate / max(len(running), 1)
        lines.append(f"    queue: ~{fmt_time(queued)} more at the current speed")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("profile", choices=sorted(PROFILES))
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    parser.add_argument("--jobs", type=int, help="cells at a time (local: default the number of cores; ray: default "
                        "as many as the cluster's free CPUs take)")  # fmt: skip
    parser.add_argument("--only", nargs="+", help="rows to run, e.g. rpm/cair-push bw/sac")
    parser.add_argument("--seeds", nargs="+", type=int)
    parser.add_argument("--progress-every", type=float, default=30.0, help="seconds between progress lines")
    parser.add_argument("--dry-run", action="store_true", help="print the cells' commands and exit")
    parser.add_argument(
        "--time-limit",
        help="start only the cells that should finish within this time from now (e.g. 2h30m, 90m, 5400), "
        "by the same row's finished cells; the others are left for the next sitting",
    )
    parser.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local: processes on this machine; ray: one Ray task per cell (pip install -e '.[cluster]')",
    )
    ray_group = parser.add_argument_group("ray backend")
    ray_group.add_argument(
        "--address",
        help="the cluster: 'auto' (the one started on this machine with `ray start`), "
        "'host:port', or 'ray://host:port' (Ray Client); default: start Ray on this machine",
    )
    ray_group.add_argument("--gpus-per-cell", type=float, default=0.0, help="GPUs (or a fraction) each cell reserves")
    ray_group.add_argument(
        "--shared-results",
        action="store_true",
        help="the results folder is at the same path on "
        "every node (a shared filesystem): workers write cells there instead of sending them back",
    )
    ray_group.add_argument("--retries", type=int, default=2,
                           help="times a cell lost with its worker or node is rerun (default 2)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.backend == "local" and (args.address or args.gpus_per_cell or args.shared_results):
        parser.error("--address, --gpus-per-cell and --shared-results are options of --backend ray")
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    if args.gpus_per_cell < 0 or args.retries < 0:
        parser.error("--gpus-per-cell and --retries cannot be negative")
    deadline = None
    if args.time_limit is not None:
        try:
            limit = parse_duration(args.time_limit)
        except ValueError as error:
            parser.error(f"--time-limit: {error}")
        if limit <= 0:
            parser.error(f"--time-limit must be more than zero, got {args.time_limit!r}")
        deadline = time.time() + limit

    results = args.results.resolve()
    cells = make_cells(args.profile, results, args.only, args.seeds)
    if args.dry_run:
        for cell in cells:
            print(("[done] " if cell.is_done() else "") + " ".join(cell.command()))
        return 0
    pending = [c for c in cells if not c.is_done()]
    backend = LocalBackend(args) if args.backend == "local" else RayBackend(args)
    print(f"profile {args.profile}: {len(cells)} cells, {len(cells) - len(pending)} already done, {len(pending)} to run, "
          f"{backend.describe()}")  # fmt: skip
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        failed = run_profile(backend, cells, pending, args.progress_every, deadline, lambda c: estimate_seconds(c, results))
    except KeyboardInterrupt:
        for label in backend.stop():
            print(f"stopped {label} (next time it goes on from its last checkpoint, or from scratch without one)")
        return 130
    finally:
        backend.close()
    return 1 if failed else 0


def run_profile(
    backend: Backend,
    cells: list[Cell],
    pending: list[Cell],
    progress_every: float,
    deadline: float | None = None,
    estimate: Callable[[Cell], float | None] | None = None,
) -> list[str]:
    """
    Run the pending cells on a backend, reporting as they start and end; the labels of the failed ones. With a
    ``deadline`` (a ``time.time()``), a cell is started only if its ``estimate`` (seconds; None: nothing to go by)
    fits before it. The estimate is asked when the cell is due to start, so cells finished meanwhile count.
    """
    done, failed, total = len(cells) - len(pending), [], len(cells)
    t0 = last_report = time.time()
    pending, left = list(pending), []
    while pending or backend.running():
        while pending and backend.has_room():
            cell = pending.pop(0)
            expected = estimate(cell) if deadline is not None and estimate is not None else None
            if deadline is not None and expected is not None and time.time() + expected > deadline:
                left.append(cell.label)
                print(f"later  {cell.label}: about {fmt_time(expected)}, "
                      f"{fmt_time(max(deadline - time.time(), 0))} left", flush=True)  # fmt: skip
                continue
            backend.submit(cell)
            estimated = f" (about {fmt_time(expected)})" if expected is not None else ""
            print(f"start  {cell.label}{estimated}", flush=True)
        for cell, ok, seconds in backend.collect(timeout=1.0):
            if ok:
                done += 1
                print(f"done   {cell.label} in {fmt_time(seconds)}", flush=True)
            else:
                failed.append(cell.label)
                print(f"FAILED {cell.label}; see {cell.folder / 'train.log'}", flush=True)
        if time.time() - last_report >= progress_every and backend.running():
            running = backend.progress()
            queued = pending + backend.waiting()
            print(progress(running, len(queued), sum(c.budget.steps for c in queued), done, total, t0), flush=True)
            last_report = time.time()
    print(f"finished: {done}/{total} cells done" + (f", failed: {failed}" if failed else "")
          + (f", left for a later sitting (would not finish in time): {left}" if left else ""))  # fmt: skip
    return failed


class Backend:
    """Where cells run. ``submit`` a cell, ``collect`` the finished ones (each written to its folder here)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args

    def describe(self) -> str:
        raise NotImplementedError

    def has_room(self) -> bool:
        raise NotImplementedError

    def submit(self, cell: Cell) -> None:
        raise NotImplementedError

    def collect(self, timeout: float) -> list[tuple[Cell, bool, float]]:
        """The cells that finished: (cell, done?, seconds it ran)."""
        raise NotImplementedError

    def running(self) -> list[Cell]:
        """Cells submitted and not yet collected."""
        raise NotImplementedError

    def waiting(self) -> list[Cell]:
        """Submitted cells that have not started (queued by the backend)."""
        return []

    def progress(self) -> list[tuple[Cell, int, float]]:
        raise NotImplementedError

    def stop(self) -> list[str]:
        """Stop every running cell (they stay unfinished, to be rerun); their labels."""
        raise NotImplementedError

    def close(self) -> None:
        pass


class LocalBackend(Backend):
    """Processes on this machine, up to ``--jobs`` at a time (default: one per core)."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__(args)
        self.jobs = args.jobs or os.cpu_count() or 1
        self.processes: dict[int, tuple[Cell, subprocess.Popen]] = {}

    def describe(self) -> str:
        return f"{self.jobs} at a time"

    def has_room(self) -> bool:
        return len(self.processes) < self.jobs

    def submit(self, cell: Cell) -> None:
        process = start(cell)
        self.processes[process.pid] = (cell, process)

    def collect(self, timeout: float) -> list[tuple[Cell, bool, float]]:
        time.sleep(timeout)
        finished = []
        for pid, (cell, process) in list(self.processes.items()):
            if process.poll() is not None:
                del self.processes[pid]
                finished.append((cell, finish(cell, process), time.time() - process.started))  # type: ignore[attr-defined]
        return finished

    def running(self) -> list[Cell]:
        return [cell for cell, _ in self.processes.values()]

    def progress(self) -> list[tuple[Cell, int, float]]:
        return [(c, steps_done(c.folder), time.time() - p.started) for c, p in self.processes.values()]  # type: ignore[attr-defined]

    def stop(self) -> list[str]:
        for _, process in self.processes.values():
            process.terminate()
            process.wait()
        return [cell.label for cell, _ in self.processes.values()]


def execute(args: list[str], folder: Path, report=None) -> dict:
    """
    Run a cell's zoo command (``python <args>``) in ``folder`` to its end, as a Ray task does on its worker; the
    outcome for cell.json. ``report(steps, seconds)`` is called every few seconds while it runs.
    """
    code = installed_code_version()  # the code the cell is about to import, on the machine that runs it
    started = time.time()
    process = launch(args, folder, kill_with_parent=True)
    while process.poll() is None:
        time.sleep(2.0)
        if report is not None:
            report(steps_done(folder), time.time() - started)
    package = installed_package_folder()
    make_portable(folder, [str(package.parent)] if package else [])
    return {
        "returncode": process.returncode,
        "python": platform.python_version(),
        "wall_seconds": round(time.time() - started, 1),
        "code": code,
        "node": platform.node(),
        "niceness": os.nice(0),  # Ray runs its workers, and so the cells, at niceness 15 unless told otherwise
    }


def installed_package_folder() -> Path | None:
    import importlib.util

    spec = importlib.util.find_spec("sb3_cair")
    return Path(spec.origin).parent if spec is not None and spec.origin else None


def ray_cell(args: list[str], label: str, folder: str, shared: bool, board) -> tuple[dict, bytes | None]:
    """
    The Ray task of one cell. With a shared results folder it runs in the cell's ``folder`` there; otherwise in a
    folder of its own on the worker (named after the cell, so that a rerun of a lost attempt on that node clears
    what the lost one left), whose files it returns (a gzipped tar) for the driver to unpack into ``folder``.
    """
    import hashlib
    import io
    import tarfile
    import tempfile

    board.started.remote(label)

    def report(steps: int, seconds: float) -> None:
        board.update.remote(label, steps, seconds)

    if shared:  # a rerun after a lost worker finds the lost attempt's files: start clean (keep the driver's marker)
        here = Path(folder)
        if not here.is_dir():
            raise FileNotFoundError(
                f"--shared-results: the cell's folder {folder} does not exist on node {platform.node()}; the results "
                "folder must be at the same path on every node (or leave --shared-results out to send files back)."
            )
        if "--trained-agent" not in args:  # a resumed cell keeps its earlier sittings' files
            for leftover in here.iterdir():
                if leftover.name != "cell.json":
                    shutil.rmtree(leftover) if leftover.is_dir() else leftover.unlink()
        return execute(args, here, report), None
    results = hashlib.sha1(folder.encode()).hexdigest()[:12]  # the head's folder of this cell: results apart
    here = Path(tempfile.gettempdir()) / "sb3-cair-cells" / results / label
    shutil.rmtree(here, ignore_errors=True)
    here.mkdir(parents=True)
    try:
        outcome = execute(args, here, report)
        clean_checkpoints(here)  # not sent back: hundreds of MB, and the cell is over
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
            for path in sorted(here.iterdir()):
                tar.add(path, arcname=path.name)
        return outcome, buffer.getvalue()
    finally:
        shutil.rmtree(here, ignore_errors=True)


class ProgressBoard:
    """A Ray actor (no CPU) where running cells report their steps, for the driver's progress lines."""

    def __init__(self) -> None:
        self.cells: dict[str, tuple[int, float]] = {}

    def started(self, label: str) -> None:
        self.cells[label] = (0, 0.0)

    def update(self, label: str, steps: int, seconds: float) -> None:
        self.cells[label] = (steps, seconds)

    def snapshot(self) -> dict[str, tuple[int, float]]:
        return dict(self.cells)


class RayBackend(Backend):
    """
    One Ray task per cell, reserving one CPU (and ``--gpus-per-cell``), running the same command as the local
    backend on whichever node Ray picks. Every node needs sb3-cair installed (the same commit); this script itself
    travels with the task. A cell lost with its worker or node is rerun by Ray (``--retries``).
    """

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__(args)
        try:
            import ray
        except ImportError:
            raise SystemExit("--backend ray needs Ray: pip install -e '.[cluster]' (on every node)") from None
        import logging

        self.ray = ray
        if __name__ != "__main__":  # imported (not run as a script): workers cannot import this file, send it whole
            ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        options: dict = {"logging_level": logging.WARNING, "log_to_driver": False}
        if args.address is None:
            options.update(num_cpus=args.jobs or os.cpu_count() or 1, include_dashboard=False)
        ray.init(address=args.address, **options)
        self.task = ray.remote(ray_cell).options(
            num_cpus=1, num_gpus=args.gpus_per_cell, max_retries=args.retries, retry_exceptions=False
        )
        self.board = ray.remote(num_cpus=0)(ProgressBoard).remote()
        self.refs: dict = {}  # object ref -> cell

    def describe(self) -> str:
        resources = self.ray.cluster_resources()
        cluster = f"{int(resources.get('CPU', 0))} CPUs" + (f", {resources['GPU']:g} GPUs" if resources.get("GPU") else "")
        where = self.args.address or "this machine (started here)"
        limit = f"at most {self.args.jobs} at a time" if self.args.jobs else "as many at a time as the free CPUs take"
        return f"on Ray at {where} ({cluster}), {limit}"

    def has_room(self) -> bool:
        if self.args.jobs is not None:
            return len(self.refs) < self.args.jobs
        if self.args.time_limit is not None:  # a cell Ray queued would start later than estimated
            return len(self.refs) < max(int(self.ray.cluster_resources().get("CPU", 1)), 1)
        return True

    def submit(self, cell: Cell) -> None:
        # A cell resumes only where its folder is the worker's (--shared-results): checkpoints are not sent around.
        if not self.args.shared_results:
            (cell.folder / "cell.json").unlink(missing_ok=True)  # so that it starts clean
        resume_from = cell.prepare("ray")
        args = cell.command(resume_from)[1:]
        ref = self.task.remote(args, cell.label, str(cell.folder), self.args.shared_results, self.board)
        self.refs[ref] = cell

    def collect(self, timeout: float) -> list[tuple[Cell, bool, float]]:
        if not self.refs:
            time.sleep(timeout)
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=len(self.refs), timeout=timeout)
        finished = []
        for ref in ready:
            cell = self.refs.pop(ref)
            try:
                outcome, files = self.ray.get(ref)
            except Exception as error:  # the task raised, or its worker was lost more often than --retries
                (cell.folder / "train.log").write_text(f"the Ray task of this cell failed:\n{error}\n")
                cell.record({"backend": "ray", "returncode": None, "error": f"{type(error).__name__}: {error}"})
                finished.append((cell, False, 0.0))
                continue
            if files is not None:
                self._unpack(files, cell.folder)
            finished.append((cell, cell.record({"backend": "ray", **outcome}), outcome["wall_seconds"]))
        return finished

    @staticmethod
    def _unpack(files: bytes, folder: Path) -> None:
        import io
        import tarfile

        with tarfile.open(fileobj=io.BytesIO(files), mode="r:gz") as tar:
            if hasattr(tarfile, "data_filter"):  # refuse links and paths outside the folder
                tar.extractall(folder, filter="data")
            else:  # pragma: no cover - Python before 3.10.12 / 3.11.4
                tar.extractall(folder)  # files written by this profile's own task

    def running(self) -> list[Cell]:
        return list(self.refs.values())

    def _snapshot(self) -> dict[str, tuple[int, float]]:
        return self.ray.get(self.board.snapshot.remote())  # type: ignore[attr-defined,return-value]

    def waiting(self) -> list[Cell]:
        started = self._snapshot()
        return [cell for cell in self.refs.values() if cell.label not in started]

    def progress(self) -> list[tuple[Cell, int, float]]:
        started = self._snapshot()
        return [(cell, *started[cell.label]) for cell in self.refs.values() if cell.label in started]

    def stop(self) -> list[str]:
        for ref in self.refs:
            self.ray.cancel(ref, force=True)
        return [cell.label for cell in self.refs.values()]

    def close(self) -> None:
        self.ray.shutdown()


if __name__ == "__main__":
    sys.exit(main())
