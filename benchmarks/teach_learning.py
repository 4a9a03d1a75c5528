"""
How fast the Teach learner learns a teacher, in isolation, on Robot Push Multi.

    python benchmarks/teach_learning.py --teacher oracle --tolerance 0.2 --steps 10000 --seed 0 \\
        -p teach_gamma:0.0 teach_bc_coef:0.4 --name gamma0-bc0.4

CAIR is trained with the shipped Robot Push Multi settings (``hyperparams/cair.yml``) and the teacher chosen,
with the overrides of ``-p``. ``--mode teach`` (default) studies Teach alone: it acts from Teach's own
(stochastic) policy and Env is not trained, so the states are the ones Teach's policy visits and nothing but
the feedback moves the learner; ``--mode cair`` is CAIR as shipped (the blend acts, both learners train).

Every ``--eval-every`` steps, Teach's deterministic action is judged:

- on states the learner visited (the last ``--visited`` observations of the run; oracle teachers only): the
  share the oracle approves (every dimension within its tolerance);
- along its own trajectories (``--episodes`` episodes from seeded resets 10_000, 10_001, ...): the teacher's
  approval, the task success at the end, the share of episodes that bring the ball to a goal at any time,
  gripper-ball contact.

Next to it, with oracle teachers, the supervised bound: an MLP of Teach's size (inputs standardized) fit by
regression to the oracle's actions on the states Teach received feedback on (the same number of labels),
judged in the same two ways. Teach only hears +1/-1 about its own actions; the bound sees the oracle's action
itself, so it is what imitation could do with as many labels.

Teachers: ``oracle`` (the scripted expert, ``--tolerance``), ``oracle-net`` (a trained network distilled
from the expert, ``--oracle-net PATH``, see ``benchmarks/distill_oracle.py``), ``push``, ``pg``.
Writes ``<results>/<teacher>/<mode>/<name>/seed_<seed>.json``; ``--report`` tables every such file under
``--results`` into ``<results>/report.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
from _common import code_version, write_result
from diagnose import deterministic_actor, rollouts
from distill_oracle import fit

HERE = Path(__file__).resolve().parent
DEFAULT_RESULTS = HERE / "results" / "teach_learning"
EVAL_SEED = 10_000

# The Robot Push Multi entry of hyperparams/cair.yml (the learners' settings the study starts from).
RPM_SETTINGS: dict[str, Any] = {
    "learning_rate": 1e-3,
    "buffer_size": 1_000_000,
    "batch_size": 256,
    "learning_starts": 1000,
    "gamma": 0.99,
    "tau": 0.005,
    "ent_coef": "auto",
    "kappa": 0.9,
    "teach_learning_rate": 1e-3,
    "teach_gamma": 0.99,
    "teach_ent_coef": 0.1,
    "teach_buffer_size": 100_000,
    "policy_kwargs": {"net_arch": [256, 256]},
}


def parse_overrides(items: list[str]) -> dict[str, Any]:
    import yaml

    overrides = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep:
            raise SystemExit(f"-p takes key:value pairs, got {item!r}")
        overrides[key] = yaml.safe_load(value)
    return overrides


def make_teacher_env(teacher: str, tolerance: float, oracle_net: Path | None) -> Any:
    import gymnasium as gym

    import sb3_cair.envs  # noqa: F401
    from sb3_cair.teachers import OracleTeacher, PushGoalTeacher, PushTeacher

    env = gym.make("RobotPushMulti-v0")
    if teacher == "oracle":
        return OracleTeacher(env, tolerance=tolerance)
    if teacher == "oracle-net":
        if oracle_net is None:
            raise SystemExit("--teacher oracle-net needs --oracle-net PATH (see benchmarks/distill_oracle.py)")
        from distill_oracle import load_oracle

        return OracleTeacher(env, policy=load_oracle(oracle_net), tolerance=tolerance)
    if teacher == "push":
        return PushTeacher(env)
    if teacher == "pg":
        return PushGoalTeacher(env)
    raise SystemExit(f"unknown teacher {teacher!r}")


def teach_alone_classes() -> tuple[type, type]:
    """A CAIR that acts from Teach's own policy and trains only Teach (the study's ``--mode teach``)."""
    from stable_baselines3 import SAC

    from sb3_cair import CAIR, CAIRPolicy

    class TeachAlonePolicy(CAIRPolicy):
        def _predict(self, observation: Any, deterministic: bool = False) -> Any:
            self.last_trust = None
            return self.teach_actor(observation, deterministic)

    class TeachAlone(CAIR):
        def train(self, gradient_steps: int, batch_size: int = 64) -> None:
            if self.teach_buffer.size() >= batch_size:
                with self._teach_learner():
                    SAC.train(self, gradient_steps, batch_size)
                if self.teach_bc_coef > 0.0:
                    self._train_teach_towards_approved(gradient_steps, batch_size)

    return TeachAlone, TeachAlonePolicy


def approval(teacher: Any, obs: np.ndarray, actions: np.ndarray) -> float:
    """Share of (state, action) pairs the oracle approves (every dimension within its tolerance)."""
    oracle = np.stack([teacher.normalize(teacher.oracle_action(o)) for o in obs])
    return float(np.mean(np.abs(teacher.normalize(actions) - oracle).max(axis=1) <= teacher.tolerance))


def closed_loop(act: Any, env: Any, episodes: int) -> dict[str, float]:
    """The teacher's view of a plain ``obs -> action`` function along its own trajectories."""
    return rollouts(act, env, episodes, EVAL_SEED)


def _mean(points: list[dict[str, Any]], who: str, key: str) -> float:
    values = [p[who][key] for p in points if who in p and key in p[who]]
    return float(np.mean(values)) if values else float("nan")


def report(results: Path) -> str:
    """A markdown table of every run under ``results``: Teach (and the supervised bound) at the last evaluation
    and averaged over all evaluations."""
    import json

    lines = [
        "| teacher | mode | setting | seed | labels (approved) | Teach: visited approval, last / mean | "
        "Teach: own approval, mean | Teach: success, mean | Teach: ever at goal, mean | "
        "bound: visited approval, last | bound: own approval, mean | bound: success, mean | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for path in sorted(results.glob("*/*/*/seed_*.json")):
        r = json.loads(path.read_text())
        points, last = r["points"], r["points"][-1]
        nan = float("nan")
        approved = last.get("approved_labels", "?")
        lines.append(
            f"| {r['teacher']} | {r['mode']} | {r['setting']} | {r['seed']} | {last['labels']} ({approved}) | "
            f"{last['teach'].get('visited_approval', nan):.2f} / {_mean(points, 'teach', 'visited_approval'):.2f} | "
            f"{_mean(points, 'teach', 'approved_frac'):.2f} | {_mean(points, 'teach', 'success_end'):.2f} | "
            f"{_mean(points, 'teach', 'ever_at_goal_frac'):.2f} | "
            f"{last.get('supervised', {}).get('visited_approval', nan):.2f} | "
            f"{_mean(points, 'supervised', 'approved_frac'):.2f} | {_mean(points, 'supervised', 'success_end'):.2f} | "
            f"{r['wall_s']:.0f} |"
        )
    return "\n".join(lines).replace("nan", "-")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--report", action="store_true", help="write <results>/report.md from the runs there, and exit")
    parser.add_argument("--teacher", choices=["oracle", "oracle-net", "push", "pg"], default="oracle")
    parser.add_argument("--tolerance", type=float, default=0.2, help="oracle teachers' tolerance")
    parser.add_argument("--oracle-net", type=Path, help="with --teacher oracle-net: the distilled oracle")
    parser.add_argument("--mode", choices=["teach", "cair"], default="teach")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--eval-every", type=int, default=2000)
    parser.add_argument("--episodes", type=int, default=10, help="closed-loop episodes per evaluation")
    parser.add_argument("--visited", type=int, default=1000, help="recent visited states judged per evaluation")
    parser.add_argument("--bound-steps", type=int, default=3000, help="gradient steps of the supervised bound")
    parser.add_argument("--normalize", action="store_true", help="observations normalized by VecNormalize (as the zoo)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-p", "--params", nargs="*", default=[], help="overrides, key:value (YAML values)")
    parser.add_argument("--name", default=None, help="setting's name (default: from the overrides)")
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    args = parser.parse_args(argv)
    if args.report:
        table = report(args.results)
        (args.results / "report.md").write_text(f"Made by `python benchmarks/teach_learning.py --report`.\n\n{table}\n")
        print(table)
        return 0

    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cair import CAIR

    th.set_num_threads(1)
    overrides = parse_overrides(args.params)
    name = args.name or ("-".join(f"{k}={v}" for k, v in overrides.items()) or "shipped")
    teacher_name = args.teacher + (f"-tol{args.tolerance:g}" if args.teacher.startswith("oracle") else "")
    settings = {**RPM_SETTINGS, **overrides}
    env = make_teacher_env(args.teacher, args.tolerance, args.oracle_net)
    eval_env = make_teacher_env(args.teacher, args.tolerance, args.oracle_net)
    is_oracle = args.teacher.startswith("oracle")
    if args.mode == "teach":
        model_class, policy = teach_alone_classes()
    else:
        model_class, policy = CAIR, "MlpPolicy"
    train_env: Any = env
    if args.normalize:
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        train_env = VecNormalize(DummyVecEnv([lambda: env]), norm_reward=False)
        name += "-normalize"
    model = model_class(policy, train_env, seed=args.seed, verbose=0, **settings)
    points: list[dict[str, Any]] = []
    code = code_version()  # the code this process imported (the tree may change while it runs)
    started = time.time()
    net_arch = list(settings["policy_kwargs"].get("net_arch", [256, 256]))

    def evaluate() -> None:
        teach_act = deterministic_actor(model, "teach")
        if args.normalize:  # the learner sees normalized observations; the teacher and the buffers raw ones
            teach_raw, normalizer = teach_act, model.get_vec_normalize_env()
            teach_act = lambda o: teach_raw(normalizer.normalize_obs(o))  # noqa: E731
        n_labels = model.teach_buffer.size()
        point: dict[str, Any] = {
            "step": model.num_timesteps,
            "labels": n_labels,
            "approved_labels": int((model.teach_buffer.rewards[:n_labels] > 0).sum()),
            "wall_s": round(time.time() - started, 1),
            "teach": closed_loop(teach_act, eval_env, args.episodes),
        }
        if is_oracle and n_labels > 0:
            buffer = model.replay_buffer
            end = buffer.pos if not buffer.full else buffer.buffer_size
            visited = buffer.observations[max(0, end - args.visited) : end, 0]
            point["teach"]["visited_approval"] = approval(env, visited, np.stack([teach_act(o) for o in visited]))
            labelled = model.teach_buffer.observations[:n_labels, 0]
            labels = np.stack([env.normalize(env.oracle_action(o)) for o in labelled])
            bound = fit(labelled, labels, net_arch, args.bound_steps, args.seed)  # the same regression as the oracle's
            bound_act = lambda o: model.policy.unscale_action(bound(np.atleast_2d(o)))[0]  # noqa: E731
            point["supervised"] = closed_loop(bound_act, eval_env, args.episodes)
            point["supervised"]["visited_approval"] = approval(env, visited, np.stack([bound_act(o) for o in visited]))
        points.append(point)
        nan = float("nan")
        teach, sup = point["teach"], point.get("supervised", {})
        print(
            f"step {point['step']:>6}  labels {n_labels:>6}  Teach: visited {teach.get('visited_approval', nan):.2f} "
            f"own {teach['approved_frac']:.2f} success {teach['success_end']:.2f} "
            f"reach {teach.get('ever_at_goal_frac', 0):.2f}  | bound: visited {sup.get('visited_approval', nan):.2f} "
            f"own {sup.get('approved_frac', nan):.2f} success {sup.get('success_end', nan):.2f}",
            flush=True,
        )

    class EvalEvery(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                evaluate()
            return True

    model.learn(args.steps, callback=EvalEvery())
    out = args.results / teacher_name / args.mode / name / f"seed_{args.seed}.json"
    command = "python benchmarks/teach_learning.py " + " ".join(argv if argv is not None else __import__("sys").argv[1:])
    write_result(
        str(out),
        {
            "command": command,
            "teacher": teacher_name,
            "mode": args.mode,
            "setting": name,
            "overrides": overrides,
            "seed": args.seed,
            "steps": args.steps,
            "wall_s": round(time.time() - started, 1),
            "code": code,
            "points": points,
        },
        ["setting", "wall_s"],
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
