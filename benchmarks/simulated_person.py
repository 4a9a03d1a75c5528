"""
A person's minutes, simulated end to end: how long a person would teach until CAIR walks (BipedalWalker-v3, a
return above 100) or reaches 50% success (Robot Push Multi, reading B), at a given pace. Both as the mean of three
consecutive deterministic evaluations, a level one lucky evaluation cannot make (``runs.level_reached_at``).

    python benchmarks/simulated_person.py --env BipedalWalker-v3 --paces 25 10 --seeds 0 1 2 --max-minutes 30

A live session as ``python -m sb3_cair.teach`` runs it (``HumanTeacher``, its credit window, toggle mode, the live
settings: ``learning_starts`` 200 and the feedback horizon of the window), with the person a
:class:`sb3_cair.human.simulated.SimulatedPerson`: it judges the frame on screen with the seeable rule
(BipedalWalker-v3) or the goal-push rule (Robot Push Multi), reacts 0.3-0.8 s after seeing it, gets 10% of its
judgements wrong, decides at most 3 times a second, and holds a value in toggle mode while its judgements agree.
Time is simulated (``PersonClock``): the steps keep the pace exactly and the updates take none of it, i.e. a
machine that keeps the pace with the entry's updates per step (RESULTS.md section 13 measures how far this one
does). Every ``--eval-every`` steps (5,000, the long profile's schedule) the deterministic policy is evaluated on
``--eval-episodes`` episodes; a run stops at the first evaluation that ends three in a row whose mean passes the bar,
or after ``--max-minutes`` of the person's time.

Beside it, from the long profile's cells (the quick one's where the long one has none; no person): SAC alone and
CAIR with the paper's teacher on every step (no delay, no error; on Robot Push Multi also with the goal-push rule
the person judges with), their steps to the same bar converted to minutes at each pace. ``--algo sac`` runs SAC
alone with the same live settings: it hears no feedback, so it runs once per seed at the fastest of ``--paces``, and
that run is read at each pace (``at_pace``).
Writes ``--out`` (JSON), one row per env, pace and seed.
"""

from __future__ import annotations

import argparse
import glob
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from _common import code_version, write_result
from diagnose import rollouts
from runs import level_reached_at

HERE = Path(__file__).resolve().parent
#: the rule the person judges with and the bar, by task
TASKS = {
    "BipedalWalker-v3": {"rule": "SeeableTeacher", "bar": ("return", 100.0), "long": "bw"},
    "RobotPushMultiReach-v0": {"rule": "GoalPushTeacher", "bar": ("success", 0.5), "long": "rpmb"},
}


def evaluate(model: Any, env_id: str, episodes: int, seed: int) -> dict[str, float]:
    """Mean return and success (0 where the task reports none) of the deterministic policy over episodes from reset
    seeds ``10_000 * (seed + 1)``, ``+ 1``, ..."""
    import gymnasium as gym

    env = gym.make(env_id)
    done = rollouts(lambda obs: model.predict(obs, deterministic=True)[0], env, episodes, 10_000 * (seed + 1))
    env.close()
    return {"return": done["return_mean"], "success": float(np.nan_to_num(done["success_end"]))}


def sac_entry(env_id: str) -> str | None:
    """The hyperparameter file of SAC's row in the profiles: the package's (Robot Push Multi) or the zoo's own."""
    import rl_zoo3

    from sb3_cair.zoo import resolve_conf_file

    return resolve_conf_file("sac", env_id, None) or str(Path(rl_zoo3.__file__).parent / "hyperparams" / "sac.yml")


#: consecutive evaluations whose mean must pass the bar
WINDOW = 3


def first_at_bar(env_id: str, evaluations: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The last evaluation of the first :data:`WINDOW` in a row whose mean passes the task's bar, or ``None``."""
    metric, bar = TASKS[env_id]["bar"]
    at = level_reached_at(np.array([e[metric] for e in evaluations]), bar, WINDOW)
    return evaluations[at] if at is not None else None


def run(
    env_id: str, pace: float, seed: int, max_minutes: float, eval_every: int, eval_episodes: int, algo: str = "cair"
) -> dict[str, Any]:
    """One session: CAIR taught by the simulated person, or (``algo="sac"``) SAC alone with the same live settings
    for the same steps (no person: it hears no feedback; the pace only turns its steps into minutes)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    import sb3_cair.teachers as teachers
    from sb3_cair import CAIR
    from sb3_cair.human import FeedbackSource, HumanTeacher
    from sb3_cair.human.simulated import PersonClock, SimulatedPerson
    from sb3_cair.human.teacher import PERSON_WINDOW
    from sb3_cair.teach import hyperparameters, live_settings

    torch.set_num_threads(1)
    task = TASKS[env_id]
    clock = PersonClock()
    params = hyperparameters(algo, env_id, None if algo == "cair" else sac_entry(env_id), [])
    params.pop("n_timesteps", None)
    policy = params.pop("policy")
    settings = live_settings("cair", params, set(), PERSON_WINDOW)
    if algo == "sac":  # a live session's learning_starts; SAC has no feedback to credit
        settings = {k: v for k, v in settings.items() if k == "learning_starts"}
    params.update(settings)
    person = env = None
    if algo == "cair":
        source = FeedbackSource(steps_per_second=pace, clock=clock)
        rule = getattr(teachers, task["rule"])(gym.make(env_id), key="judgement")
        person = SimulatedPerson(rule, source, clock, seed=seed)
        env = HumanTeacher(person, source, sleep=clock.sleep, encode=lambda frame: b"")
        model: Any = CAIR(policy, env, seed=seed, **params)
    else:
        model = SAC(policy, gym.make(env_id), seed=seed, **params)
    metric, bar = task["bar"]
    evaluations: list[dict[str, Any]] = []
    started = time.time()

    def minutes(steps: int) -> float:  # the person's time (SAC's: its steps at the pace)
        return clock.t / 60 if algo == "cair" else steps / pace / 60

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                result = evaluate(model, env_id, eval_episodes, seed)
                evaluations.append({"steps": self.num_timesteps, "minutes": minutes(self.num_timesteps), **result,
                                    "cpu_minutes": (time.time() - started) / 60})  # fmt: skip
                print(algo, env_id, pace, seed, evaluations[-1], flush=True)
                if first_at_bar(env_id, evaluations) is not None:
                    return False
            return minutes(self.num_timesteps) < max_minutes

    model.learn(int(max_minutes * 60 * pace) + eval_every, callback=Evaluate())
    passed = first_at_bar(env_id, evaluations)
    return {
        "algo": algo,
        "env_id": env_id,
        "pace": pace,
        "seed": seed,
        "bar": f"mean of {WINDOW} consecutive deterministic evaluations' {metric} >= {bar:g}",
        "minutes_to_bar": passed["minutes"] if passed else None,
        "steps_to_bar": passed["steps"] if passed else None,
        "max_minutes": max_minutes,
        "evaluations": evaluations,
        "person": person.stats() if person is not None else None,
        "steps_with_feedback": env.feedback_given if env is not None else 0,
        "steps": int(model.num_timesteps),
        "live_settings": {k: repr(v) for k, v in settings.items()},
        "cpu_minutes": (time.time() - started) / 60,
    }


def at_pace(row: dict[str, Any], pace: float, max_minutes: float) -> dict[str, Any]:
    """SAC's run (``row``, at any pace) as it reads at ``pace``: SAC hears no feedback, so the pace only turns its
    steps into minutes, and one run at the fastest pace stands for every slower one (its steps cover theirs). The
    evaluations after ``max_minutes`` at ``pace`` are left out."""
    if row["algo"] != "sac":
        raise ValueError(f"only SAC's runs read at another pace; this one is {row['algo']!r}'s: run it at {pace:g}")
    last = int(max_minutes * 60 * pace)
    evaluations = [{**e, "minutes": e["steps"] / pace / 60} for e in row["evaluations"] if e["steps"] <= last]
    passed = first_at_bar(row["env_id"], evaluations)
    return {
        **row,
        "pace": pace,
        "max_minutes": max_minutes,
        "evaluations": evaluations,
        "minutes_to_bar": passed["minutes"] if passed else None,
        "steps_to_bar": passed["steps"] if passed else None,
        "read_from_pace": row["pace"],
    }


def long_profile_reference(env_id: str, paces: list[float]) -> dict[str, Any]:
    """SAC and CAIR (the paper's teacher on every step; on Robot Push Multi the goal-push rule's too) from the long
    profile's cells (else the quick one's): steps to the bar, and the minutes they are at each pace."""
    task = TASKS[env_id]
    metric, bar = task["bar"]
    rows: dict[str, Any] = {}
    # CAIR with the paper's teacher, and on Robot Push Multi with the person's own rule too (goal-push)
    for row in ("sac", "cair-seeable") if env_id.startswith("Bipedal") else ("sac", "cair-push", "cair-goalpush"):
        per_seed = {}
        cells = HERE / "results" / "long" / task["long"] / row
        if not cells.exists():  # not run at the long budget yet: the quick profile's cells (20,000 steps)
            cells = HERE / "results" / "quick" / task["long"] / row
        per_seed["profile"] = cells.parts[-3]
        for path in sorted(glob.glob(str(cells / "seed_*" / "logs/*/*/evaluations.npz"))):
            with np.load(path) as data:
                values = data["results"].mean(axis=1) if metric == "return" else data["successes"].mean(axis=1)
                steps = data["timesteps"]
            at = level_reached_at(values, bar, WINDOW)
            first = int(steps[at]) if at is not None else None
            seed = Path(path).parts[-5]
            per_seed[seed] = {
                "steps_to_bar": first,
                "last_evaluation_steps": int(steps[-1]),
                "minutes_to_bar": {f"{p:g}": (first / p / 60 if first else None) for p in paces},
            }
        rows[row] = per_seed
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="BipedalWalker-v3", choices=sorted(TASKS))
    parser.add_argument("--algo", default="cair", choices=("cair", "sac"),
                        help="cair: taught by the simulated person; sac: SAC alone, same live settings and steps")  # fmt: skip
    parser.add_argument("--paces", type=float, nargs="+", default=[25.0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--max-minutes", type=float, default=30.0, help="the person's minutes at most, per run")
    parser.add_argument("--eval-every", type=int, default=5000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", default=None, help="default: benchmarks/results/simulated_person_<env>.json")
    args = parser.parse_args(argv)
    if any(seed in (6, 7, 8) for seed in args.seeds):
        parser.error("seeds 6, 7 and 8 are reserved for the hand-over's confirmation")
    out = args.out or str(HERE / "results" / f"simulated_person_{args.env}_{args.algo}.json")
    rows: list[dict[str, Any]] = []
    code = code_version()
    # SAC's pace only turns its steps into minutes: one run per seed at the fastest pace stands for the others
    paces = [max(args.paces)] if args.algo == "sac" else args.paces
    for pace in paces:
        for seed in args.seeds:
            done = run(args.env, pace, seed, args.max_minutes, args.eval_every, args.eval_episodes, args.algo)
            if args.algo == "sac":
                rows.extend(at_pace(done, p, args.max_minutes) for p in args.paces)
            else:
                rows.append(done)
            result = {  # written after every run, so that a sitting cut short keeps the runs it finished
                "command": f"python benchmarks/simulated_person.py --env {args.env} --algo {args.algo} "
                f"--paces {' '.join(f'{p:g}' for p in args.paces)} --seeds {' '.join(map(str, args.seeds))} "
                f"--max-minutes {args.max_minutes:g} --eval-every {args.eval_every} --eval-episodes {args.eval_episodes}",
                "code": code,
                "person": "SimulatedPerson defaults: reaction 0.3-0.8 s, 10% wrong, 3 decisions/s at most, toggle after "
                "1 s agreeing"
                if args.algo == "cair"
                else None,
                "rows": rows,
                "summary": [
                    {
                        "pace": r["pace"],
                        "seed": r["seed"],
                        "minutes_to_bar": r["minutes_to_bar"],
                        "steps_to_bar": r["steps_to_bar"],
                    }
                    for r in rows
                ],
                "long_profile_reference": long_profile_reference(args.env, args.paces),
            }
            write_result(out, result, ["summary"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
