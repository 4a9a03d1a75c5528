"""What a backend does (``Backend``), and starting a cell's training process (``launch``), for both backends."""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
from pathlib import Path

from .cell import Cell, processor, threads_of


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
    """Start ``python <args>`` (this interpreter) in ``folder``, output to ``folder/train.log``, with OpenMP's and
    MKL's threads those of the command's ``--num-threads`` (one without it)."""
    threads = str(threads_of(args))
    env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    with open(folder / "train.log", "w") as log:  # the child keeps its own handle
        return subprocess.Popen([sys.executable, *args], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=folder,
                                preexec_fn=_die_with_parent if kill_with_parent else None)  # fmt: skip


class LoadMeter:
    """
    What else the machine ran while a cell ran, for wall-clock comparisons: the 1-minute load average, sampled each
    time ``sample`` is called, and the CPU seconds of the cell's process (its own, all its threads; Linux's
    ``/proc``). Call ``sample`` before reaping the process, so that its last reading is its final one.
    """

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.loads: list[float] = []
        self.cpu_seconds: float | None = None

    def sample(self) -> None:
        with contextlib.suppress(OSError):  # no load average on this system
            self.loads.append(os.getloadavg()[0])
        try:
            with open(f"/proc/{self.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()  # after the command's name, which may hold spaces
            self.cpu_seconds = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime
        except (OSError, IndexError, ValueError):
            pass  # not Linux, or the process already reaped: keep the last reading

    def summary(self) -> dict:
        """For cell.json: the load average's mean and max over the samples, the CPU seconds, the cores and the
        processor."""
        loads = self.loads
        return {
            "load_average": {"mean": round(sum(loads) / len(loads), 2), "max": round(max(loads), 2), "samples": len(loads)}
            if loads
            else None,
            "cpu_seconds": round(self.cpu_seconds, 1) if self.cpu_seconds is not None else None,
            "cores": os.cpu_count(),
            "cpu": processor(),
        }
