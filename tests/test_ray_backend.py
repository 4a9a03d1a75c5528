"""
``benchmarks/run.py --backend ray`` on a real Ray cluster started on this machine (loopback only, 2 CPUs, token
authentication): the smoke profile through it, its driver killed mid-profile and started again, a worker killed
mid-cell (Ray reruns the cell), and the same cells and report as ``--backend local``.
"""

import hashlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from tests.test_benchmarks import ENV, ROOT, run

RAY = Path(sys.executable).with_name("ray")


def launch(command: list[str], log: Path, env: dict, cwd: Path = ROOT) -> subprocess.Popen:
    with open(log, "w") as out:  # the child keeps its own handle
        return subprocess.Popen(command, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_cluster():
    """A Ray head on 127.0.0.1 (Ray's loopback mode), 2 CPUs, its own token; yields (address, env for clients)."""
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths must fit in 107 bytes
    port, client_port = free_port(), free_port()
    env = {
        **ENV,
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",  # bind to and advertise 127.0.0.1, not the machine's address
        "RAY_AUTH_TOKEN": secrets.token_hex(32),
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_worker_niceness": "0",  # cells at the priority of the local backend's (Ray's default is 15)
    }
    head = launch(
        [str(RAY), "start", "--head", "--block", "--num-cpus", "2", "--num-gpus", "0", "--node-ip-address", "127.0.0.1",
         "--port", str(port), "--ray-client-server-port", str(client_port), "--include-dashboard", "false",
         "--temp-dir", str(temp), "--object-store-memory", str(200 * 2**20), "--disable-usage-stats"],
        temp / "head.log", env, cwd=temp,
    )  # fmt: skip
    try:
        deadline = time.time() + 120
        while "Ray runtime started" not in (temp / "head.log").read_text():
            assert head.poll() is None and time.time() < deadline, (temp / "head.log").read_text()[-3000:]
            time.sleep(0.5)
        yield f"127.0.0.1:{port}", env
    finally:
        head.send_signal(signal.SIGTERM)  # --block: the head stops its processes and exits
        try:
            head.wait(60)
        except subprocess.TimeoutExpired:
            head.kill()
        shutil.rmtree(temp, ignore_errors=True)


def training_runs() -> dict[int, str]:
    """The smoke profile's training processes now running (pid -> command line)."""
    found = {}
    for proc in Path("/proc").iterdir():
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError):
            continue
        if "sb3_cair.train" in cmdline and "learning_starts:100" in cmdline:
            found[int(proc.name)] = cmdline
    return found


def parent_of(pid: int) -> int:
    return int((Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[1])


def wait_for(condition, what: str, timeout: float = 300.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.5)
    raise AssertionError(f"timed out waiting for {what}")


def statuses(results: Path) -> dict[str, str]:
    return {
        str(c.parent.relative_to(results)): json.loads(c.read_text())["status"]
        for c in sorted(results.glob("smoke/*/*/seed_*/cell.json"))
    }


@pytest.mark.expensive
def test_smoke_profile_on_a_local_ray_cluster(tmp_path, ray_cluster):
    address, env = ray_cluster
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    run(["benchmarks/run.py", "smoke", "--results", str(local)])
    driver_cmd = [sys.executable, "benchmarks/run.py", "smoke", "--backend", "ray", "--address", address,
                  "--results", str(on_ray), "--progress-every", "2"]  # fmt: skip

    # 1. The driver killed while both cells run: nothing is marked done, and no training run is left behind.
    driver = launch(driver_cmd, tmp_path / "driver1.log", env)
    wait_for(lambda: len(training_runs()) == 2, "both cells to start on the cluster")
    driver.kill()
    driver.wait()
    assert set(statuses(on_ray).values()) == {"running"}, statuses(on_ray)
    wait_for(lambda: not training_runs(), "the killed driver's cells to stop", timeout=120)

    # 2. Started again: both cells rerun from scratch. One worker is killed mid-cell; Ray reruns that cell.
    driver = launch(driver_cmd, tmp_path / "driver2.log", env)
    first = wait_for(lambda: sorted(training_runs()), "a cell to start again")[0]
    worker = parent_of(first)
    assert "ray::" in (Path("/proc") / str(worker) / "cmdline").read_bytes().decode(errors="replace"), "not a Ray worker"
    os.kill(worker, signal.SIGKILL)
    wait_for(lambda: first not in training_runs(), "the killed worker's training run to stop", timeout=60)
    assert driver.wait(600) == 0, (tmp_path / "driver2.log").read_text()[-3000:]
    out = (tmp_path / "driver2.log").read_text()
    assert "0 already done, 2 to run" in out and "finished: 2/2 cells done" in out, out[-3000:]
    assert "cells done 0/2, running" in out  # progress lines, from the cluster's workers
    assert set(statuses(on_ray).values()) == {"done"}
    # The workers' own folders for the cells: the lost attempts' cleared by the reruns, the finished ones removed.
    for name in statuses(on_ray):
        worker_folder = (
            Path(tempfile.gettempdir()) / "sb3-cair-cells" / hashlib.sha1(str(on_ray / name).encode()).hexdigest()[:12]
        )
        assert not [p for p in worker_folder.rglob("*") if p.is_file()], worker_folder

    # 3. The same cells as the local backend's: same files, same evaluations, portable records.
    for name in statuses(local):
        a, b = local / name, on_ray / name
        files = sorted(str(p.relative_to(a)) for p in a.rglob("*") if p.is_file())
        assert files == sorted(str(p.relative_to(b)) for p in b.rglob("*") if p.is_file())
        ours, theirs = (np.load(next(c.glob("logs/*/*/evaluations.npz"))) for c in (a, b))
        for key in ("timesteps", "results", "successes", "ep_lengths"):
            np.testing.assert_array_equal(ours[key], theirs[key], err_msg=f"{name}: {key}")
        record, local_record = (json.loads((c / "cell.json").read_text()) for c in (b, a))
        assert record["backend"] == "ray" and local_record["backend"] == "local"
        assert record["command"] == local_record["command"] and record["niceness"] == local_record["niceness"]
        assert record["code"] not in ("", "?") and record["python"].count(".") == 2
        for path in [*b.glob("logs/*/*/*/*.yml"), *b.glob("logs/*/*/*/command.txt")]:
            text = path.read_text()
            assert str(ROOT) not in text and sys.executable not in text and "sb3-cair-cells" not in text, path

    # 4. The same report, but for wall-clock: the tables' columns by steps are equal (a column whose header names
    # wall-clock or cost, such as "success at SAC's wall-clock", depends on each machine's timing and is left out).
    def tables(results: Path) -> list[str]:
        report = run(["benchmarks/summarize.py", str(results / "smoke"), "--out", str(results / "report.md")])
        kept, lines = [], []
        for line in report.splitlines():
            cells = line.strip().strip("|").split("|")
            if line.startswith("| row |"):
                kept = [i for i, c in enumerate(cells) if not any(w in c for w in ("wall-clock", "minutes", "second", "CPU"))]
            elif line.startswith("| cair-push | 1 |") or line.startswith("| sac | 1 |"):
                lines.append("|".join(cells[i] for i in kept))
        return lines

    assert tables(local) == tables(on_ray) and len(tables(local)) >= 2


class Board:
    """Stands in for the progress actor: records what the task reports."""

    def __init__(self):
        self.calls = []
        self.started = self.update = self

    def remote(self, *args):
        self.calls.append(args)


def _runner():
    """The runner's package (``benchmarks/runner``), its rooms imported."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import runner
    from runner import ray_backend  # noqa: F401

    return runner


@pytest.mark.parametrize("shared", [False, True])
def test_the_ray_task_runs_the_command_in_a_cell_folder_and_sends_back_its_files(tmp_path, shared):
    """The worker side of a cell, without Ray: ``python <args>`` runs in a folder, its files come back (or stay in
    the shared folder), a lost attempt's leftovers are cleared first, the driver's marker is kept."""
    runner = _runner()
    folder = tmp_path / "smoke" / "rpm" / "sac" / "seed_0"
    folder.mkdir(parents=True)
    (folder / "cell.json").write_text('{"status": "running"}')
    (folder / "leftover.txt").write_text("from a lost attempt")
    script = "import os, sys, time; os.makedirs('logs/x/y'); open('logs/x/y/out.txt', 'w').write(sys.executable)"
    board = Board()
    outcome, files = runner.ray_backend.ray_cell(["-c", script], "rpm/sac/seed_0", str(folder), shared, board)
    assert outcome["returncode"] == 0 and outcome["python"].count(".") == 2 and outcome["code"] not in ("", "?")
    assert outcome["cpu_seconds"] >= 0 and outcome["load_average"]["samples"] >= 1  # the worker node's load
    assert board.calls[0] == ("rpm/sac/seed_0",)
    if shared:
        assert files is None and not (folder / "leftover.txt").exists()
        here = folder
    else:
        assert (folder / "leftover.txt").exists()  # the head's folder is the driver's to clear
        here = tmp_path / "unpacked"
        here.mkdir()
        runner.ray_backend.RayBackend._unpack(files, here)
    assert (here / "logs" / "x" / "y" / "out.txt").read_text() == sys.executable
    assert (here / "train.log").exists()
    assert json.loads((folder / "cell.json").read_text()) == {"status": "running"}


def test_a_shared_folder_missing_on_the_worker_says_what_to_do(tmp_path):
    runner = _runner()
    with pytest.raises(FileNotFoundError, match="must be at the same path on every node"):
        runner.ray_backend.ray_cell(["-c", "pass"], "a/b/seed_0", str(tmp_path / "nowhere"), True, Board())


def test_a_failing_command_is_a_failed_outcome_not_an_exception(tmp_path):
    runner = _runner()
    args = ["-c", "raise SystemExit(3)"]
    outcome, files = runner.ray_backend.ray_cell(args, "a/b/seed_0", str(tmp_path / "f"), False, Board())
    assert outcome["returncode"] == 3 and files is not None


def test_ray_options_without_the_ray_backend_are_refused(tmp_path):
    result = subprocess.run(
        [sys.executable, "benchmarks/run.py", "smoke", "--results", str(tmp_path), "--address", "auto"],
        cwd=ROOT, env=ENV, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert result.returncode == 2 and "options of --backend ray" in result.stderr
    assert not list(tmp_path.iterdir())  # nothing started, nothing written
