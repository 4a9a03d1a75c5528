"""What a backend does (``Backend``), and starting a cell's training process (``launch``), for both backends."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from .cell import Cell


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
    """Start ``python <args>`` (this interpreter) in ``folder``, one thread, output to ``folder/train.log``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with open(folder / "train.log", "w") as log:  # the child keeps its own handle
        return subprocess.Popen([sys.executable, *args], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=folder,
                                preexec_fn=_die_with_parent if kill_with_parent else None)  # fmt: skip
