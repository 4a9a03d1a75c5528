"""The per-seed report (benchmarks/per_seed.py) on made-up runs whose figures are known."""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import per_seed  # noqa: E402
from runs import Run  # noqa: E402

STEPS = np.arange(1, 11) * 2000


def run(row, values, trust=None, seed=0):
    values = np.asarray(values, dtype=float)
    wall = STEPS * 0.05
    return Run("rpmb", row, seed, STEPS, values, values, wall, float(wall[-1]), ["python"], "c", "t", 20_000,
               trust=None if trust is None else np.asarray(trust, dtype=float))  # fmt: skip


def test_split_gives_the_means_either_side_of_the_teachers_stop_and_the_trust_after_it():
    stops = run("cair-push-stops", [0.2] * 5 + [0.4] * 5, trust=[0.7] * 5 + [0.0, 0.1, 0.2, 0.3, 0.4])
    sac = run("sac", [0.1] * 10)
    lines = per_seed.table([stops, sac], "rpmb", None, split=10_000)
    assert "mean to 10,000 steps | mean after | trust after |" in lines[0]
    assert lines[0].count("|") == lines[1].count("|")  # the header and its rule have as many columns
    row = next(line for line in lines if line.startswith("| cair-push-stops |"))
    assert "| 0.20 | 0.40 | 0.20 |" in row  # to 10,000 steps (5 evaluations), after (5), the trust after
    assert row.count("|") == lines[0].count("|")
    baseline = next(line for line in lines if line.startswith("| sac |"))
    assert "| 0.10 | 0.10 | - |" in baseline  # SAC has no trust to show


def test_without_split_the_table_keeps_its_columns():
    lines = per_seed.table([run("sac", [0.1] * 10)], "rpmb", None)
    assert "trust after" not in lines[0] and lines[0].count("|") == lines[2].count("|") == 11


def test_rows_not_chosen_print_no_task_table(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(per_seed, "load_runs", lambda _: [run("sac", [0.1] * 10)])
    per_seed.main([str(tmp_path), "--rows", "bw/sac"])
    assert "rpmb" not in capsys.readouterr().out
