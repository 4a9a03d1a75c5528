"""
Teach a learner yourself, live, from a web page:

    python -m sb3_cair.teach --env RobotPushMulti-v0                  # CAIR, the shipped cair.yml entry
    python -m sb3_cair.teach --env RobotPushMultiDiscrete-v0 --algo dqn_tamer
    python -m sb3_cair.teach --env BipedalWalker-v3 --steps-per-second 25 -n 30000

It prints the page's address, steps the task at the set pace with CAIR (or DQN-TAMER / Deep TAMER) learning in the
same process, and credits your presses to what you saw (``sb3_cair.human``). The hyperparameters are the shipped
YAML entry of the algorithm (``-conf`` for another file) without its teacher: you are the teacher. On exit (the run's
``-n`` steps, or Ctrl-C) it saves, in ``<out>/<env>_<time>/``: the model (``model.zip``), the session
(``session.jsonl``, every press and step, see :mod:`sb3_cair.human.session`), ``summary.json`` and ``summary.png``
(feedback given over time, trust, success).
"""

from __future__ import annotations

import argparse
import ast
import datetime
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cair.human.teacher import PERSON_WINDOW

ALGOS = ("cair", "dqn_tamer", "deep_tamer")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", required=True, help="a registered env id (it must render rgb_array frames)")
    parser.add_argument("--algo", default="cair", choices=ALGOS)
    parser.add_argument("-conf", "--conf-file", default=None, help="a shipped hyperparameter file by name, or a path")
    parser.add_argument("-params", "--hyperparams", nargs="+", default=[], metavar="KEY:VALUE", help="overrides")
    parser.add_argument("-n", "--n-timesteps", type=int, default=None, help="steps to train (default: the entry's)")
    parser.add_argument("--steps-per-second", type=float, default=10.0, help="the pace (adjustable on the page)")
    parser.add_argument("--window", type=float, nargs=2, default=list(PERSON_WINDOW), metavar=("LO", "HI"),
                        help="a press is about the frames shown between HI and LO seconds before it")  # fmt: skip
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000, help="0: any free port")
    parser.add_argument("--listen-anywhere", action="store_true", help="allow a non-loopback --host (needs the token)")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--out", default="teach_runs", help="folder for the run's files")
    return parser.parse_args(argv)


def hyperparameters(algo: str, env_id: str, conf_file: str | None, overrides: list[str]) -> dict[str, Any]:
    """The YAML entry for ``env_id`` (teacher and zoo-only keys removed), with ``overrides`` applied."""
    from sb3_cair.zoo import _env_key, _load_yaml, resolve_conf_file

    path = resolve_conf_file(algo, env_id, conf_file)
    entry: dict[str, Any] = {}
    if path is not None and path.endswith((".yml", ".yaml")):
        entry = dict(_load_yaml(Path(path)).get(_env_key(env_id)) or {})
    for override in overrides:
        key, sep, value = override.partition(":")
        if not sep or not key:
            raise ValueError(f"-params takes key:value pairs, got {override!r}.")
        try:
            entry[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            entry[key] = value  # a string such as dict(net_arch=[64, 64])
    if entry.get("normalize"):
        raise ValueError("teaching live does not support normalize (VecNormalize) entries yet: give -params normalize:False.")
    for key in ("env_wrapper", "monitor_kwargs", "normalize", "n_envs", "frame_stack", "callback", "vec_env_wrapper"):
        entry.pop(key, None)
    if isinstance(entry.get("policy_kwargs"), str):
        import torch

        entry["policy_kwargs"] = eval(entry["policy_kwargs"], {"dict": dict, "nn": torch.nn, "th": torch})  # as the zoo does
    for key, value in list(entry.items()):
        if isinstance(value, str) and value.startswith("lin_"):
            from rl_zoo3.utils import linear_schedule

            entry[key] = linear_schedule(float(value[4:]))
    return entry


def make_env(env_id: str) -> Any:
    import gymnasium as gym

    import sb3_cair  # noqa: F401  (registers the tasks)

    kwargs: dict[str, Any] = {"render_mode": "rgb_array"}
    if env_id.startswith("RobotPushMulti"):
        kwargs["view"] = "top"  # the arm never hides the ball or the goals
    return gym.make(env_id, **kwargs)


def summary_figure(history: dict[str, list], path: Path) -> None:
    """Feedback given over time, trust and success per episode, one panel each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    steps = np.asarray(history["step"])
    for value, name, colour in ((1, "good", "tab:green"), (-1, "bad", "tab:red")):
        axes[0].plot(steps, np.cumsum(np.asarray(history["feedback"]) == value), label=name, color=colour)
    axes[0].set_ylabel("feedback steps (cumulative)")
    axes[0].legend()
    trust = np.asarray(history["trust"], dtype=float)
    if np.isfinite(trust).any():
        axes[1].plot(steps, trust, color="tab:blue")
    axes[1].set_ylabel("trust (mean over action dims)")
    axes[2].plot(history["episode_end_step"], history["episode_success"], "o-", color="tab:purple")
    axes[2].set_ylabel("success at episode end")
    axes[2].set_xlabel("env steps")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before MuJoCo is imported
    args = parse_args(argv)
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cair.human import FeedbackSource, HumanTeacher, SessionRecorder
    from sb3_cair.human.server import TeachingServer
    from sb3_cair.zoo import ALGORITHMS

    params = hyperparameters(args.algo, args.env, args.conf_file, args.hyperparams)
    n_timesteps = int(args.n_timesteps if args.n_timesteps is not None else params.pop("n_timesteps", 100_000))
    params.pop("n_timesteps", None)
    policy = params.pop("policy", "MlpPolicy")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out) / f"{args.env}_{stamp}"
    run_dir.mkdir(parents=True, exist_ok=False)

    source = FeedbackSource(steps_per_second=args.steps_per_second)
    recorder = SessionRecorder(run_dir / "session.jsonl", clock_start=source.clock(), env_id=args.env, algo=args.algo,
                               window=list(args.window), steps_per_second=args.steps_per_second, seed=args.seed,
                               hyperparameters={k: repr(v) for k, v in params.items()})  # fmt: skip
    holder: dict[str, Any] = {}

    def status() -> dict[str, Any]:
        trust = getattr(getattr(holder.get("model"), "policy", None), "last_trust", None)
        return {"trust": None if trust is None else float(trust.mean())}

    env = HumanTeacher(make_env(args.env), source, window=tuple(args.window), recorder=recorder, status=status)
    model = ALGORITHMS[args.algo](policy, env, seed=args.seed, verbose=0, **params)
    holder["model"] = model
    history: dict[str, list] = {"step": [], "feedback": [], "trust": [], "episode_end_step": [], "episode_success": []}

    class Track(BaseCallback):
        def _on_step(self) -> bool:
            info, done = self.locals["infos"][0], bool(self.locals["dones"][0])
            trust = status()["trust"]
            history["step"].append(self.num_timesteps)
            history["feedback"].append(int(info.get(model.feedback_key, 0)))
            history["trust"].append(np.nan if trust is None else trust)
            if done:
                history["episode_end_step"].append(self.num_timesteps)
                history["episode_success"].append(float(info.get("is_success", np.nan)))
            return not source.closed

    server = TeachingServer(source, host=args.host, port=args.port, allow_remote=args.listen_anywhere)
    url = server.start()
    print(f"Teach at {url}  (keys: k / up = good, j / down = bad, t = toggle mode, c = clear, space = pause)", flush=True)
    print(f"Saving to {run_dir} on exit (Ctrl-C stops early).", flush=True)
    interrupted = False
    try:
        model.learn(n_timesteps, callback=Track())
    except KeyboardInterrupt:
        interrupted = True
    finally:
        source.close()
        server.stop()
        recorder.close()
        model.save(run_dir / "model")
        env.close()
        summary = {
            "env_id": args.env,
            "algo": args.algo,
            "steps": int(model.num_timesteps),
            "interrupted": interrupted,
            "presses": recorder.presses,
            "presses_about_no_transition": recorder.dropped_presses,
            "feedback_steps": int(sum(v != 0 for v in history["feedback"])),
            "episodes": len(history["episode_end_step"]),
            "success_rate_last_10": float(np.nanmean(history["episode_success"][-10:]))
            if history["episode_success"]
            else None,
            "achieved_steps_per_second": env.achieved_pace,
            "frame_latency_ms_median": float(np.median(source.frame_latencies) * 1000) if source.frame_latencies else None,
            "files": ["model.zip", "session.jsonl", "summary.png"],
        }
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        if history["step"]:
            summary_figure(history, run_dir / "summary.png")
        print(f"Saved {run_dir}: {json.dumps(summary)}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
