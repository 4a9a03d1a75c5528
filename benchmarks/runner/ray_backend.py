"""The Ray backend: one Ray task per cell, on whichever node of the cluster Ray picks."""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import time
from pathlib import Path

from .backend import Backend, LoadMeter, launch
from .cell import Cell, clean_checkpoints, make_portable, steps_done
from .version import code_version, installed_package_folder


def execute(args: list[str], folder: Path, report=None) -> dict:
    """
    Run a cell's zoo command (``python <args>``) in ``folder`` to its end, as a Ray task does on its worker; the
    outcome for cell.json. ``report(steps, seconds)`` is called every few seconds while it runs.
    """
    code = code_version()  # the code the cell is about to import, on the machine that runs it
    started = time.time()
    process = launch(args, folder, kill_with_parent=True)
    meter = LoadMeter(process.pid)
    while True:
        meter.sample()  # before reaping, so that the last reading is the process's final one
        if process.poll() is not None:
            break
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
        **meter.summary(),  # the worker's node's load
    }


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
        # Workers cannot import the runner (it is not installed, only sb3-cair is): its tasks travel whole.
        ray.cloudpickle.register_pickle_by_value(sys.modules[__package__])
        options: dict = {"logging_level": logging.WARNING, "log_to_driver": False}
        if args.address is None:
            options.update(num_cpus=args.jobs or os.cpu_count() or 1, include_dashboard=False)
        ray.init(address=args.address, **options)
        self.task = ray.remote(ray_cell).options(
            num_cpus=args.threads, num_gpus=args.gpus_per_cell, max_retries=args.retries, retry_exceptions=False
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
