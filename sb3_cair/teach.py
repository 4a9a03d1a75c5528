"""
Teach a learner yourself, live, from a web page:

    python -m sb3_cair.teach --env RobotPushMulti-v0                  # CAIR, the shipped cair.yml entry
    python -m sb3_cair.teach --env RobotPushMultiDiscrete-v0 --algo dqn_tamer
    python -m sb3_cair.teach --env BipedalWalker-v3 --steps-per-second 25 -n 30000

It prints the page's address, steps the task at the set pace with CAIR (or DQN-TAMER / Deep TAMER) learning in the
same process (its gradient updates in a thread of their own, :mod:`sb3_cair.human.concurrent`, so the robot keeps the
pace; ``--learner inline`` for SB3's own loop), and credits your presses to what you saw (``sb3_cair.human``). The
hyperparameters are the shipped YAML entry of the algorithm (``-conf`` for another file) without its teacher: you are
the teacher. On exit (the run's
``-n`` steps, or Ctrl-C) it saves, in ``<out>/<env>_<time>/``: the model (``model.zip``), the session
(``session.jsonl``, every press and step, see :mod:`sb3_cair.human.session`), ``summary.json`` and ``summary.png``
(the presses and toggle holds, return and success per episode, pauses and stop-teaching, and trust when
the learner has one).
"""

from __future__ import annotations

import argparse
import ast
import datetime
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cair.human.guard import check_remote
from sb3_cair.human.progress import episode_record, no_teacher_reference
from sb3_cair.human.source import HOLDS, MAX_PACE
from sb3_cair.human.summary import history_from_session, rolling_mean, summary_figure  # noqa: F401  (re-exported)
from sb3_cair.human.teacher import PERSON_WINDOW

ALGOS = ("cair", "dqn_tamer", "deep_tamer")
#: ``learning_starts`` of a live session unless ``-params`` sets it: 200 steps are 20 s at 10 steps/s, so the first
#: presses change what the person sees within about a minute (the shipped entries' 1,000 are 100 s).
LIVE_LEARNING_STARTS = 200
#: Frame sizes (pixels, square) a live session renders at, by the start of the task's env ids: Robot Push Multi's frames
#: cost most of a step (MuJoCo's software rendering here: 35 ms at 480 pixels, 23 ms at 320), which the pace must hold.
LIVE_FRAME_SIZE = {"RobotPushMulti": 320}
#: What the page says the task is and what the person teaches, by env id prefix.
TASKS = {
    "RobotPushMultiReach": "Robot Push Multi: the robot should push the ball to any of the four corner goals (the "
    "episode ends when it gets there). Press good when it moves the ball towards a goal, bad otherwise.",
    "RobotPushMulti": "Robot Push Multi: the robot should push the ball to any of the four corner goals and leave it "
    "there. Press good when it moves the ball towards a goal (or leaves it at one), bad otherwise.",
    "BipedalWalker": "BipedalWalker: the walker should walk to the right without falling. Press good when it moves "
    "forward steadily, bad when it stumbles, stalls or falls.",
}


def task_line(env_id: str) -> str:
    """The page's line about ``env_id`` (the longest matching prefix of :data:`TASKS`)."""
    for prefix in sorted(TASKS, key=len, reverse=True):
        if env_id.startswith(prefix):
            return TASKS[prefix]
    return f"{env_id}: press good when the agent does what you want, bad when it does not."


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_cair.teach", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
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
    parser.add_argument("--allowed-host", action="append", default=None, metavar="NAME",
                        help="a name the page is reached by (Host header; default: loopback, or this machine's)")  # fmt: skip
    parser.add_argument(
        "--start-now", action="store_true", help="step from launch (for scripts); by default the robot waits for the start"
    )
    parser.add_argument(
        "--single-teacher",
        action="store_true",
        help="one page teaches (the first opened; a reload of it teaches again); the others watch",
    )
    parser.add_argument("--hold", choices=HOLDS, default="pace",
                        help="when learning falls behind the robot: keep the pace (fewer updates per step; default) or "
                        "keep the updates per step (the robot slows); the page can switch it")  # fmt: skip
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--learner", choices=("thread", "inline"), default="thread",
                        help="thread: gradient updates beside the stepping, so the robot keeps its pace (default); "
                        "inline: SB3's loop, the robot waiting for each batch of updates")  # fmt: skip
    parser.add_argument("--frame-size", type=int, default=None, metavar="PIXELS",
                        help="square frames of this many pixels, for envs that take width and height (default: "
                        "320 for Robot Push Multi, whose rendering is most of a step's time; the page scales it)")  # fmt: skip
    parser.add_argument("--out", default="teach_runs", help="folder for the run's files")
    args = parser.parse_args(argv)
    try:  # refused here, in one line, before the learner is imported or anything is written
        check_remote(args.host, args.listen_anywhere)
        if args.frame_size is not None and not 64 <= args.frame_size <= 2048:
            raise ValueError(f"--frame-size takes 64 to 2048 pixels, got {args.frame_size}.")
        lo, hi = args.window
        if not 0 <= lo < hi:
            raise ValueError(f"--window takes LO HI seconds with 0 <= LO < HI, got {lo} {hi}.")
    except ValueError as error:
        raise SystemExit(f"{parser.prog}: error: {error}") from None
    return args


def short_session_warning(n_timesteps: int, learning_starts: int) -> str | None:
    """The warning for a session that ends before the learner makes its first update (None if it does not)."""
    if n_timesteps > learning_starts:
        return None
    return (
        f"-n {n_timesteps} ends the session before learning starts (learning_starts={learning_starts}): the saved "
        "model will have made no update. Give a larger -n, or -params learning_starts:<fewer>."
    )


def feedback_horizon(window: tuple[float, float]) -> int:
    """The transitions back a press may be credited to: the window's far end at the fastest pace the page allows."""
    return math.ceil(window[1] * MAX_PACE) + 2


def hyperparameters(algo: str, env_id: str, conf_file: str | None, overrides: list[str]) -> dict[str, Any]:
    """The YAML entry for ``env_id`` (teacher and zoo-only keys removed), with ``overrides`` applied."""
    from sb3_cair.zoo import env_key, load_yaml, resolve_conf_file

    path = resolve_conf_file(algo, env_id, conf_file)
    entry: dict[str, Any] = {}
    if path is not None and path.endswith((".yml", ".yaml")):
        entry = dict(load_yaml(Path(path)).get(env_key(env_id)) or {})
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


def live_settings(algo: str, params: dict[str, Any], overridden: set[str], window: tuple[float, float]) -> dict[str, Any]:
    """
    The settings a live session changes from the YAML entry, unless ``-params`` gives them (``overridden``): a
    ``learning_starts`` of at most :data:`LIVE_LEARNING_STARTS`, a ``feedback_horizon`` that holds the credit
    window at the fastest pace (:func:`feedback_horizon`), and for DQN-TAMER ``h_from_start`` (H guides the robot
    from the first step instead of SB3's uniformly random warm-up).
    """
    settings: dict[str, Any] = {}
    if "learning_starts" not in overridden and int(params.get("learning_starts", 100)) > LIVE_LEARNING_STARTS:
        settings["learning_starts"] = LIVE_LEARNING_STARTS
    if "feedback_horizon" not in overridden:
        horizon = max(int(params.get("feedback_horizon", 100)), feedback_horizon(window))
        if horizon != params.get("feedback_horizon", 100):
            settings["feedback_horizon"] = horizon
    if algo in ("dqn_tamer", "deep_tamer") and "h_from_start" not in overridden and not params.get("h_from_start", False):
        settings["h_from_start"] = True
    return settings


def live_frame_size(env_id: str) -> int | None:
    """:data:`LIVE_FRAME_SIZE`'s size for ``env_id`` (every id of the task: both readings, Goal, Discrete), or None."""
    return next((size for task, size in LIVE_FRAME_SIZE.items() if env_id.startswith(task)), None)


def make_env(env_id: str, frame_size: int | None = None) -> Any:
    """The env a person watches: rendering ``rgb_array`` frames (Robot Push Multi from the top, ``frame_size``
    pixels square if given, else :data:`LIVE_FRAME_SIZE`'s or the env's own)."""
    import gymnasium as gym

    import sb3_cair  # noqa: F401  (registers the tasks)

    kwargs: dict[str, Any] = {"render_mode": "rgb_array"}
    if env_id.startswith("RobotPushMulti"):
        kwargs["view"] = "top"  # the arm never hides the ball or the goals
    size = frame_size if frame_size is not None else live_frame_size(env_id)
    if size is not None:
        kwargs.update(width=size, height=size)
    try:
        env = gym.make(env_id, **kwargs)
    except TypeError as error:
        if frame_size is not None and ("width" in str(error) or "height" in str(error)):
            raise ValueError(
                f"--frame-size: {env_id} does not take a frame size (its renderer has no width/height)."
            ) from None
        raise
    simulation = getattr(getattr(env.unwrapped, "task", env.unwrapped), "model", None)
    if env_id.startswith("RobotPushMulti") and simulation is not None:
        # MuJoCo's offscreen multisampling (4 samples) is most of a frame's cost in software rendering: 31-39 ms
        # against 8-16 ms without, at 320 px on this machine, for edges a little less smooth (read when the
        # renderer is made, at the first frame).
        simulation.vis.quality.offsamples = 0
    return env


class StopSignals:
    """
    Within this context, SIGTERM and SIGHUP (a closed terminal, a logout, a cluster's pre-emption) end the session as
    Ctrl-C does: a ``KeyboardInterrupt`` in the main thread, so that the model, the session and the summary are saved.
    ``received`` names the signal that ended it. The handlers before are put back on exit.
    """

    SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))

    def __init__(self) -> None:
        self.received: str | None = None
        self._before: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.received is None:  # (a second signal while saving is left to the first's KeyboardInterrupt)
            self.received = signal.Signals(signum).name
            raise KeyboardInterrupt(self.received)

    def __enter__(self) -> StopSignals:
        for signum in self.SIGNALS:
            self._before[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        for signum, handler in self._before.items():
            signal.signal(signum, handler)


def finite_or_none(value: Any) -> Any:
    """``value`` with every NaN or infinite float (at any depth of dicts and lists) as None: JSON has no NaN."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before MuJoCo is imported
    args = parse_args(argv)
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cair.human import FeedbackSource, HumanTeacher, SessionRecorder, load_session
    from sb3_cair.human.concurrent import ConcurrentLearner
    from sb3_cair.human.server import TeachingServer
    from sb3_cair.zoo import ALGORITHMS

    try:  # before anything is said or written: a refusal leaves nothing behind
        task_env = make_env(args.env, args.frame_size)
    except ValueError as error:
        raise SystemExit(f"python -m sb3_cair.teach: error: {error}") from None
    params = hyperparameters(args.algo, args.env, args.conf_file, args.hyperparams)
    n_timesteps = int(args.n_timesteps if args.n_timesteps is not None else params.pop("n_timesteps", 100_000))
    params.pop("n_timesteps", None)
    policy = params.pop("policy", "MlpPolicy")
    overridden = {override.partition(":")[0] for override in args.hyperparams}
    live_defaults = live_settings(args.algo, params, overridden, tuple(args.window))
    params.update(live_defaults)
    if live_defaults:
        print("Live-session settings (-params overrides them): "
              + ", ".join(f"{k}={v}" for k, v in live_defaults.items()), flush=True)  # fmt: skip
    starts = int(params.get("learning_starts", 100))
    short = short_session_warning(n_timesteps, starts)
    if short is not None:
        print(f"Warning: {short}", file=sys.stderr, flush=True)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out) / f"{args.env}_{stamp}"
    run_dir.mkdir(parents=True, exist_ok=False)

    source = FeedbackSource(steps_per_second=args.steps_per_second, wait_for_start=not args.start_now, hold=args.hold)
    recorder = SessionRecorder(run_dir / "session.jsonl", clock_start=source.clock(), env_id=args.env, algo=args.algo,
                               window=list(args.window), steps_per_second=args.steps_per_second, seed=args.seed,
                               learner=args.learner,
                               hyperparameters={k: repr(v) for k, v in params.items()})  # fmt: skip
    holder: dict[str, Any] = {}

    def status() -> dict[str, Any]:
        trust = getattr(getattr(holder.get("model"), "policy", None), "last_trust", None)
        learner = holder.get("learner")
        ratio = learner.stats()["updates_per_step"] if learner is not None else None
        asked = learner.updates_per_step if learner is not None else None
        return {"trust": None if trust is None else float(trust.mean()), "updates_per_step": ratio,
                "updates_per_step_asked": asked, "learning_starts": starts}  # fmt: skip

    env = HumanTeacher(task_env, source, window=tuple(args.window), recorder=recorder, status=status)
    model = ALGORITHMS[args.algo](policy, env, seed=args.seed, verbose=0, **params)
    holder["model"] = model
    learner = None
    if args.learner == "thread":  # the page's choice of what to keep is read at every step
        learner = ConcurrentLearner(model, actor_late=lambda: env.lagging, hold=lambda: source.hold)
    holder["learner"] = learner
    history: dict[str, list] = {"step": [], "feedback": [], "trust": [], "episode_end_step": [], "episode_success": [],
                                "episode_return": [], "over_time": [], "episode_ever_at_goal": [],
                                "episode_ball_off_table": [], "episodes": []}  # fmt: skip

    class Track(BaseCallback):
        def _on_step(self) -> bool:
            info, done = self.locals["infos"][0], bool(self.locals["dones"][0])
            trust = status()["trust"]
            history["step"].append(self.num_timesteps)
            history["feedback"].append(int(info.get(model.feedback_key, 0)))
            history["trust"].append(np.nan if trust is None else trust)
            if done:
                now = status()
                history["over_time"].append({  # what the pace and the learning were, episode by episode
                    "step": self.num_timesteps, "steps_per_second_asked": source.pace, "hold": source.hold,
                    "achieved_steps_per_second": env.achieved_pace, "updates_per_step": now["updates_per_step"],
                })  # fmt: skip
                history["episode_end_step"].append(self.num_timesteps)
                history["episode_success"].append(float(info.get("is_success", np.nan)))
                for key in ("ever_at_goal", "ball_off_table"):  # (Robot Push Multi: what the ball did)
                    history[f"episode_{key}"].append(float(info.get(key, np.nan)))
                history["episode_return"].append(float(info.get("episode", {}).get("r", np.nan)))
                first = history["episode_end_step"][-2] if len(history["episode_end_step"]) > 1 else 0
                length = max(1, self.num_timesteps - first)  # this episode's steps: the last entries
                credited = history["feedback"][-length:]
                trusts = [t for t in history["trust"][-length:] if np.isfinite(t)]
                record = episode_record(len(history["episode_end_step"]) - 1, self.num_timesteps, info,
                                        good=sum(v > 0 for v in credited), bad=sum(v < 0 for v in credited),
                                        trust=float(np.mean(trusts)) if trusts else None)  # fmt: skip
                history["episodes"].append(record)
                source.add_episode(record)  # the page's live view
            return not source.closed

    server = TeachingServer(source, host=args.host, port=args.port, allow_remote=args.listen_anywhere,
                            task=task_line(args.env), allowed_hosts=args.allowed_host,
                            single_teacher=args.single_teacher, saved_to=str(run_dir),
                            reference=no_teacher_reference(args.env))  # fmt: skip
    url = server.start()
    print(f"Teach at {url}  (keys: k / up = good, j / down = bad, t = toggle mode, c = clear, space = pause)", flush=True)
    if not args.start_now:
        print("The robot waits for you: open the page and press start (space).", flush=True)
    print(f"Saving to {run_dir} on exit (Ctrl-C stops early).", flush=True)
    interrupted: str | None = None
    ending = StopSignals()
    try:
        with ending:
            (learner or model).learn(n_timesteps, callback=Track())
    except KeyboardInterrupt:
        interrupted = ending.received or "SIGINT"
    finally:
        source.close()
        server.stop()
        env.close()  # records what the person did after the last step
        recorder.close()
        model.save(run_dir / "model")
        summary = {
            "env_id": args.env,
            "algo": args.algo,
            "steps": int(model.num_timesteps),
            "interrupted": interrupted is not None,
            "ended_by": interrupted or "the run's -n steps",
            "presses": recorder.presses,
            "presses_about_no_transition": recorder.dropped_presses,
            "feedback_steps": int(sum(v != 0 for v in history["feedback"])),
            "episodes": len(history["episode_end_step"]),
            "per_episode": history["episodes"],  # each episode's end step, return, success, credited signals, trust
            "no_teacher_reference": (no_teacher_reference(args.env) or {}).get("source"),
            "success_rate_last_10": float(np.nanmean(history["episode_success"][-10:]))
            if history["episode_success"]
            else None,
            "steps_per_second_asked": source.pace,
            "achieved_steps_per_second": env.session_pace,  # the whole session's, pauses left out
            "frame_gaps_over_0.25s": len(env.frame_gaps),
            "longest_frame_gap_s": round(max(env.frame_gaps), 3) if env.frame_gaps else None,
            "frame_latency_ms_median": float(np.median(source.frame_latencies) * 1000) if source.frame_latencies else None,
            "updates": int(getattr(model, "_n_updates", 0)),
            "learner": args.learner,
            "updates_per_step": learner.stats()["updates_per_step"] if learner is not None else None,
            "updates_per_step_asked": learner.updates_per_step if learner is not None else None,
            "hold": source.hold,
            "seconds_held_for_updates": learner.held_for_updates if learner is not None else None,
            "learning_starts": starts,
            "over_time": history["over_time"],  # per episode: the pace asked and achieved, the updates per step
            "files": ["model.zip", "session.jsonl", "summary.png"],
        }
        summary = finite_or_none(summary)
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
        if history["step"]:
            session = load_session(run_dir / "session.jsonl")
            summary_figure(
                {**history, **history_from_session(session)}, run_dir / "summary.png", reference=no_teacher_reference(args.env)
            )
        print(f"Saved {run_dir}: {json.dumps(summary)}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
