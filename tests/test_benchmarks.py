"""The benchmark pipeline end to end on the smoke profile, and the quick start (both in subprocesses)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def run(args, cwd=ROOT, timeout=600):
    result = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout, check=False
    )
    assert result.returncode == 0, f"{args} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result.stdout


@pytest.mark.expensive
def test_smoke_profile_runs_resumes_and_reports(tmp_path):
    out = run(["benchmarks/run.py", "smoke", "--results", str(tmp_path), "--progress-every", "2"])
    assert "finished: 2/2 cells done" in out
    cells = sorted(tmp_path.glob("smoke/*/*/seed_*/cell.json"))
    assert len(cells) == 2 and all(json.loads(c.read_text())["status"] == "done" for c in cells)
    codes = {json.loads(c.read_text())["code"] for c in cells}  # the commit each cell ran
    assert len(codes) == 1 and codes.pop() not in ("", "?")
    # A finished cell is never rerun; an unfinished one starts again from scratch.
    interrupted = cells[0]
    interrupted.write_text(json.dumps({"status": "running"}))
    (interrupted.parent / "leftover.txt").write_text("from the interrupted attempt")
    out = run(["benchmarks/run.py", "smoke", "--results", str(tmp_path)])
    assert "1 already done, 1 to run" in out and not (interrupted.parent / "leftover.txt").exists()
    assert json.loads(interrupted.read_text())["status"] == "done"
    report = run(["benchmarks/summarize.py", str(tmp_path / "smoke")])
    assert "steps to 50% success" in report and "| cair-push | 1 |" in report and "| sac | 1 |" in report
    assert "torch" in report and "<cell>/logs" in report and "sb3-cair commit the cells ran" in report
    assert "success, mean of all evaluations" in report
    for png in ("rpm_steps.png", "rpm_wallclock.png"):
        assert (tmp_path / "smoke" / png).stat().st_size > 1000
    # The trust measurement reads the CAIR cell only (SAC has no teacher to trust).
    run(["benchmarks/trust.py", str(tmp_path / "smoke"), "--steps", "30"])
    trust = json.loads((tmp_path / "smoke" / "trust.json").read_text())
    assert list(trust["rows"]) == ["rpm/cair-push"] and trust["cells"][0]["steps"] == 30
    assert 0.0 <= trust["rows"]["rpm/cair-push"]["trust_mean"] <= trust["cells"][0]["kappa"]


@pytest.mark.expensive
def test_quickstart(tmp_path):
    out = run(["-m", "sb3_cair.quickstart", "--env", "Pendulum-v1", "--steps", "400", "--eval-freq", "200",
               "--eval-episodes", "1", "--out", str(tmp_path / "qs")])  # fmt: skip
    assert "episode return" in out
    assert (tmp_path / "qs" / "learning_curve.png").exists()
    assert (tmp_path / "qs" / "cair" / "Pendulum-v1_1" / "Pendulum-v1.zip").exists()
