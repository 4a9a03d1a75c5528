"""What a reader runs: the README's commands and example, the documentation's examples, and the generated verdicts.

The documentation itself is built by ``.ci/run`` with warnings as errors (``python -m sphinx -W``)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
TESTS = Path(__file__).resolve().parent

#: Every command the README shows, by its first words, and where it runs: ``.ci/run`` or a test (file::function,
#: which must exist), at a small budget where the README's would take minutes.
WALKER = "test_zoo.py::test_the_shipped_walker_plays_and_records_right_after_install"
TEACH = "test_human.py::test_teach_command_trains_live_and_saves_model_session_and_summary"
README_COMMANDS = {
    "pip install torch==2.13.0": ".ci/run",  # (scripts/install.sh)
    "pip install -e .": ".ci/run",
    'pip install -e ".[human]"': ".ci/run",  # (the tests extra includes it)
    'pip install -e ".[docs]"': ".ci/run",
    "bash scripts/quickstart.sh": "test_benchmarks.py::test_quickstart",  # (install.sh, then sb3_cair.quickstart)
    "bash .ci/run": ".ci/run",
    "python -m sb3_cair.enjoy --algo cair --env BipedalWalker-v3 -f trained/": WALKER,
    "python -m sb3_cair.record_video --algo cair --env BipedalWalker-v3 -f trained/": WALKER,
    "python -m sb3_cair.teach --env RobotPushMulti-v0": TEACH,
    "python -m sb3_cair.train --algo cair --env RobotPushMultiReach-v0": "test_zoo.py::test_train_every_entry",
    "python -m sb3_cair.train --algo cair --env BipedalWalker-v3 -conf cair_paper": "test_zoo.py::test_train_every_entry",
    "python -m sphinx -W --keep-going -b html docs docs/_build/html": ".ci/run",
}


def fenced(text: str, language: str) -> list[str]:
    """The bodies of the fenced blocks of ``language`` (```` ```python ```` but not ```` ```{code-block} python ````)."""
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


def run_python(code: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_readme_is_a_product_page():
    lines = README.read_text().splitlines()
    assert len(lines) <= 220, f"README.md has {len(lines)} lines: move detail into docs/"
    for number, line in enumerate(lines, 1):
        if line.startswith("|") and not set(line) <= set("|-: "):
            for cell in line.strip("|").split("|"):
                assert len(cell.split()) <= 40, f"README.md:{number}: a table cell of {len(cell.split())} words"


def test_every_readme_command_runs_in_a_test_or_in_ci():
    commands = [
        line.split("#")[0].strip()
        for block in fenced(README.read_text(), "bash")
        for line in block.splitlines()
        if line.split("#")[0].strip()
    ]
    assert commands
    ci = (ROOT / ".ci" / "run").read_text()
    for command in commands:
        covered = [where for prefix, where in README_COMMANDS.items() if command.startswith(prefix)]
        assert covered, f"README command {command!r} is run by no test: add one and list it in README_COMMANDS"
        for where in covered:
            if where == ".ci/run":
                continue
            test_file, function = where.split("::")
            assert f"def {function}(" in (TESTS / test_file).read_text(), f"{where} does not exist"
    assert "scripts/install.sh" in ci and "sphinx -W" in ci and "pytest" in ci


@pytest.mark.expensive
def test_readme_example_runs(tmp_path):
    (example,) = fenced(README.read_text(), "python")
    short = example.replace(".learn(50_000, progress_bar=True)", ".learn(300)")
    assert short != example, "the README example's budget changed: update this test's substitution"
    short = short.replace('CAIR("MlpPolicy", env, kappa=0.9)', 'CAIR("MlpPolicy", env, kappa=0.9, learning_starts=100)')
    result = run_python(short, tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]


DOC_PAGES = sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md") if fenced(p.read_text(), "python"))


def test_the_documentation_has_examples():
    assert {"guide/cair.md", "guide/teachers.md", "guide/tamer.md"} <= set(DOC_PAGES)


@pytest.mark.expensive
@pytest.mark.parametrize("page", DOC_PAGES)
def test_documentation_examples_run(page, tmp_path):
    """Each page's Python examples, in order, in one fresh interpreter (as a reader pastes them)."""
    code = "\n\n".join(fenced((DOCS / page).read_text(), "python"))
    result = run_python(code, tmp_path)
    assert result.returncode == 0, f"docs/{page}:\n{result.stderr[-3000:]}"


def test_verdicts_page_and_readme_table_equal_their_regeneration():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import claims
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    judged = claims.verdicts()
    assert claims.page(judged) == claims.PAGE.read_text(), "run python benchmarks/claims.py"
    assert claims.readme(judged, README.read_text()) == README.read_text(), "run python benchmarks/claims.py"
    assert len(judged) == len(claims.CLAIMS) and all(verdict for _, verdict, _, _ in judged)


def test_a_confirmation_claim_is_pending_until_every_row_has_every_seed():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import claims
        from runs import Run
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))

    def run(row, seed, success):
        steps = np.arange(1, 21) * 5000
        return Run("rpmb", row, seed, steps, np.full(20, success), np.zeros(20), steps / 10.0, 2000.0, [], "", "", 100_000)

    judge = claims.once_complete(claims.faster("cair", ("sac",)), ("cair", "sac"), (13, 14))
    rows = {"cair": [run("cair", 13, 0.6), run("cair", 14, 0.6)], "sac": [run("sac", 13, 0.2)]}
    assert judge(rows) == ("pending", "3 of 4 cells finished", [13, 14])
    rows["sac"].append(run("sac", 14, 0.2))
    verdict, number, seeds = judge(rows)
    assert verdict == "supported" and "3.00 times" in number and seeds == [13, 14]


def test_the_walker_confirmation_claim_needs_every_evaluation_from_20000_steps_and_every_seed_at_the_end():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import claims
        from runs import Run
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))

    steps = np.arange(1, 41) * 5000

    def run(row, seed, values):
        values = np.asarray(values, dtype=float)
        return Run("bw", row, seed, steps, values, values, steps / 10.0, 4000.0, [], "", "", 200_000)

    flat = np.full(40, -50.0)
    cair = np.full(40, 100.0)
    rows = {"cair": [run("cair", s, cair) for s in (13, 14)], "sac": [run("sac", s, flat) for s in (13, 14)],
            "td3": [run("td3", s, flat) for s in (13, 14)]}  # fmt: skip
    judge = claims.bw_above_throughout("cair")
    verdict, number, seeds = judge(rows)
    assert verdict == "supported" and "at 37 of 37 evaluations from 20,000 steps" in number and seeds == [13, 14]
    # below before 20,000 steps does not count; at one evaluation from it on does
    early_dip = cair.copy()
    early_dip[:3] = -200.0
    rows["cair"] = [run("cair", s, early_dip) for s in (13, 14)]
    assert judge(rows)[0] == "supported"
    late_dip = cair.copy()
    late_dip[20] = -200.0
    rows["cair"] = [run("cair", 13, late_dip), run("cair", 14, cair)]  # seed mean at 105,000: -50, not above
    assert judge(rows)[0] == "not supported"
    # the seed mean above, but one seed below SAC at the last evaluation
    last_low = cair.copy()
    last_low[-1] = -60.0
    rows["cair"] = [run("cair", 13, last_low), run("cair", 14, np.full(40, 300.0))]
    verdict, number, _ = judge(rows)
    assert verdict == "not supported" and "not below sac on 1 of 2 seeds" in number
