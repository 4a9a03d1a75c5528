"""
The teaching page's reference curve: what each task's entry reaches without a teacher, at each step count, from the
committed benchmark cells (SAC on the reward alone for the continuous tasks, DQN for the discrete one: the seed mean,
lowest and highest of their evaluations), packaged as ``sb3_cair/human/no_teacher.json`` for
:func:`sb3_cair.human.progress.no_teacher_reference`.

    python benchmarks/no_teacher_reference.py            # rewrite the packaged file
    python benchmarks/no_teacher_reference.py --check    # exit 1 if it differs from the cells (a test runs this)

Each task joins two profiles: the quick one's early, dense evaluations (every 2,000-3,000 steps), then the long
one's beyond the quick budget (every 5,000 steps), both on seeds 0-2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from runs import group, load_runs

RESULTS = Path(__file__).resolve().parent / "results"
OUT = Path(__file__).resolve().parents[1] / "sb3_cair" / "human" / "no_teacher.json"
#: env id -> (measure, the entry it stands for, [(profile folder, task, row), ...] in step order)
SOURCES = {
    "BipedalWalker-v3": ("return", "SAC (sac.yml)", [("quick", "bw", "sac"), ("long", "bw", "sac")]),
    "RobotPushMulti-v0": ("success", "SAC (sac.yml)", [("quick", "rpm", "sac"), ("long", "rpm", "sac")]),
    "RobotPushMultiReach-v0": ("success", "SAC (sac.yml)", [("quick", "rpmb", "sac"), ("long", "rpmb", "sac")]),
    "RobotPushMultiDiscrete-v0": ("success", "DQN (dqn.yml)", [("quick", "rpm", "dqn")]),
}


def reference(measure: str, entry: str, sources: list[tuple[str, str, str]]) -> dict:
    steps: list[int] = []
    mean: list[float] = []
    low: list[float] = []
    high: list[float] = []
    used = []
    for folder, task, row in sources:
        runs = group(load_runs(RESULTS / folder), task).get(row, [])
        if not runs:
            continue
        n = min(len(r.steps) for r in runs)
        points = runs[0].steps[:n]
        values = np.stack([(r.returns if measure == "return" else r.values)[:n] for r in runs])
        after = points > (steps[-1] if steps else 0)
        steps += [int(s) for s in points[after]]
        mean += [round(float(v), 4) for v in values.mean(axis=0)[after]]
        low += [round(float(v), 4) for v in values.min(axis=0)[after]]
        high += [round(float(v), 4) for v in values.max(axis=0)[after]]
        used.append(f"{folder}/{task}/{row}, seeds {', '.join(str(r.seed) for r in sorted(runs, key=lambda r: r.seed))}")
    what = "evaluation return" if measure == "return" else "success rate"
    return {
        "measure": measure,
        "label": f"{entry} without a teacher: {what}, mean of {len(runs)} seeds",
        "steps": steps,
        "mean": mean,
        "low": low,
        "high": high,
        "source": "benchmarks/results/" + "; ".join(used),
    }


def build() -> dict:
    return {
        "made_by": "python benchmarks/no_teacher_reference.py",
        "references": {env_id: reference(*spec) for env_id, spec in SOURCES.items()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare with the packaged file instead of writing it")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    text = json.dumps(build(), indent=1) + "\n"
    if args.check:
        same = args.out.exists() and args.out.read_text() == text
        print(f"{args.out}: {'matches the cells' if same else 'differs from the cells: rerun without --check'}")
        return 0 if same else 1
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
