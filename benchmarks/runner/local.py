"""The local backend: each cell a process on this machine, up to ``--jobs`` at a time."""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
from pathlib import Path

from .backend import Backend, LoadMeter, launch
from .cell import Cell, make_portable, steps_done
from .version import code_version

PROJECT = Path(__file__).resolve().parents[2]


def start(cell: Cell) -> subprocess.Popen:
    resume_from = cell.prepare("local")
    code = code_version()  # the code the cell is about to import
    process = launch(cell.command(resume_from)[1:], cell.folder)
    process.started = time.time()  # type: ignore[attr-defined]
    process.code = code  # type: ignore[attr-defined]
    process.meter = LoadMeter(process.pid)  # type: ignore[attr-defined]
    return process


def finish(cell: Cell, process: subprocess.Popen) -> bool:
    elapsed = time.time() - process.started  # type: ignore[attr-defined]
    make_portable(cell.folder, [str(PROJECT)])
    outcome = {
        "backend": "local",
        "returncode": process.returncode,
        "python": platform.python_version(),
        "wall_seconds": round(elapsed, 1),
        "code": process.code,  # type: ignore[attr-defined]
        "niceness": os.nice(0),
        **process.meter.summary(),  # type: ignore[attr-defined]
    }
    return cell.record(outcome)


def default_jobs(threads: int) -> int:
    """Cells at a time on this machine when ``--jobs`` is not given: as many as its cores over ``threads``."""
    return max((os.cpu_count() or 1) // threads, 1)


class LocalBackend(Backend):
    """Processes on this machine, up to ``--jobs`` at a time (default: as many as the cores over ``--threads``)."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__(args)
        self.jobs = args.jobs or default_jobs(getattr(args, "threads", 1))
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
            process.meter.sample()  # type: ignore[attr-defined]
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
