"""
One cell of a profile (a row on a seed at a budget): its zoo command, its folder and ``cell.json`` (running, done or
failed, with how it ran), the checkpoint an unfinished attempt goes on from, and what its training Monitor files say
about its steps and seconds, its sittings joined.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .profiles import KNOWN_ROWS, PROFILES, RESERVED_SEEDS, Budget, Row


@dataclass
class Cell:
    row: Row
    seed: int
    budget: Budget
    params: list[str]
    folder: Path
    threads: int = 1  # torch threads of its training (and OMP's); the profiles ran one per cell, two cells at a time

    @property
    def label(self) -> str:
        return f"{self.row.task}/{self.row.name}/seed_{self.seed}"

    def command(self, resume_from: str | None = None) -> list[str]:
        """The cell's zoo command; ``resume_from``: a checkpoint (relative to the cell's folder) to go on from."""
        cmd = [
            sys.executable, "-m", "sb3_cair.train", "--algo", self.row.algo, "--env", self.row.env_id,
            "-n", str(self.budget.steps), "--eval-freq", str(self.budget.eval_freq),
            "--eval-episodes", str(self.budget.eval_episodes), "--n-eval-envs", "1", "--seed", str(self.seed),
            "-f", "logs", "--num-threads", str(self.threads), "--verbose", "0",  # run in the cell's folder
        ]  # fmt: skip
        if self.row.conf:
            cmd += ["-conf", self.row.conf]
        if self.budget.checkpoint_every:
            cmd += ["--save-freq", str(self.budget.checkpoint_every), "--save-replay-buffer", "--exact-resume",
                    "--keep-checkpoints", "1"]  # fmt: skip
            if resume_from is not None:
                cmd += ["--trained-agent", resume_from]
        if self.budget.final_episodes:
            cmd += ["--final-eval-episodes", str(self.budget.final_episodes)]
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
            killed = {"until": "killed", "seconds": sitting_seconds(self.folder), "cpu": earlier.get("cpu")}
            sittings = [*earlier.get("sittings", []), killed]
        marker = {"status": "running", "backend": backend, "command": self.portable_command(),
                  "resumed_from_steps": point[1] if point else None, "sittings": sittings}  # fmt: skip
        if backend == "local":  # the processor this sitting runs on (a Ray worker's is in its outcome)
            marker["cpu"] = processor()
        (self.folder / "cell.json").write_text(json.dumps(marker, indent=1))
        return point[0] if point else None

    def record(self, outcome: dict) -> bool:
        """Write the cell's ``cell.json`` from what running it gave (see ``execute``); True if it is done. A resumed
        cell's ``wall_seconds`` is its training's (the sittings' up to the checkpoint they went on from, and the
        last one's); ``sittings`` has every sitting's seconds, the work lost after a checkpoint included, and its
        processor (None where it was not recorded). The machine's load, the process's CPU seconds and the processor
        (``LoadMeter``) are the last sitting's."""
        ok = outcome["returncode"] == 0 and any(self.folder.glob("logs/*/*/evaluations.npz"))
        marker = json.loads((self.folder / "cell.json").read_text()) if (self.folder / "cell.json").exists() else {}
        last = {"until": "done" if ok else "failed", "seconds": outcome.get("wall_seconds"), "cpu": outcome.get("cpu")}
        sittings = [*marker.get("sittings", []), last]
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


def make_cells(profile: str, results: Path, only: list[str] | None, seeds: list[int] | None, threads: int = 1) -> list[Cell]:
    spec = PROFILES[profile]
    selected = only or spec["rows"]
    unknown = [name for name in selected if name not in KNOWN_ROWS]
    if unknown:
        raise SystemExit(f"unknown rows {unknown}; known: {sorted(KNOWN_ROWS)}")
    reserved = sorted(s for s in (seeds or []) if RESERVED_SEEDS.get(s, profile) != profile)
    if reserved:
        raise SystemExit(
            f"seeds {reserved} are reserved for the profile {RESERVED_SEEDS[reserved[0]]!r} (a confirmation on seeds "
            "that chose nothing): run them there only, and pick other seeds here."
        )
    cells = []
    for seed in seeds if seeds is not None else spec["seeds"]:
        for name in selected:
            row = KNOWN_ROWS[name]
            folder = results / spec.get("folder", profile) / row.task / row.name / f"seed_{seed}"
            cells.append(Cell(row, seed, spec["budgets"][row.task], spec["params"], folder, threads))
    return cells


def estimate_seconds(cell: Cell, results: Path) -> float | None:
    """
    How long ``cell`` should take: the steps it has left (its budget, less the checkpoint it resumes from) times the
    seconds per env step of the slowest finished cell of the same row (task and name) in this profile's folder; if it
    has none, in another profile's folder with the same step budget (a short budget's evaluations and start-up weigh
    more per step); else in any other; None when no such cell has finished.
    """
    profile_folder = cell.folder.parents[2]
    rates: dict[int, list[float]] = {0: [], 1: [], 2: []}  # this profile's folder, same budget elsewhere, any other
    for marker in results.glob(f"*/{cell.row.task}/{cell.row.name}/seed_*/cell.json"):
        try:
            record = json.loads(marker.read_text())
            if record.get("status") == "done":
                steps = record["budget"]["steps"]
                rank = 0 if marker.parents[3] == profile_folder else 1 if steps == cell.budget.steps else 2
                rates[rank].append(record["wall_seconds"] / steps)
        except (ValueError, KeyError, TypeError, ZeroDivisionError):
            continue  # a marker from before cells recorded their budget, or not one of ours
    chosen = rates[0] or rates[1] or rates[2]
    point = cell.resume_point()
    return max(chosen) * (cell.budget.steps - (point[1] if point else 0)) if chosen else None


# What runs a cell, on this machine or on a Ray worker. Self-contained (standard library only, no globals of this
# file): a Ray task carries these functions to workers that have sb3-cair installed but not this script.
def processor() -> str:
    """The machine's processor, for cell.json: wall-clock compares cells on the same processor only (a resumed cell's
    sittings may have run on different machines). Linux's ``/proc/cpuinfo`` model name, else ``platform``'s."""
    import platform

    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass  # not Linux
    return platform.processor() or platform.machine() or "unknown"


def option(command: list[str], flag: str, default: str = "") -> str:
    """The value a cell command gives ``flag`` (``default`` without it)."""
    return command[command.index(flag) + 1] if flag in command[:-1] else default


def threads_of(command: list[str]) -> int:
    """A cell command's ``--num-threads`` (1 without it)."""
    return int(option(command, "--num-threads", "1"))


def steps_done(folder: Path) -> int:
    """Env steps so far, from the training Monitor files (all envs of the run, its sittings joined)."""
    steps, _ = monitor_timeline(folder)
    return steps[-1] if steps else 0


def run_folders(folder: Path) -> list[Path]:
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
    for run in run_folders(folder):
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
    runs = run_folders(folder)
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
