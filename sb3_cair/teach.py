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
the learner has one). A checkpoint every ``--checkpoint-every`` steps and at the end lets a session that died anyway,
or ended, go on: ``python -m sb3_cair.teach --resume <out>/<env>_<time>`` (:mod:`sb3_cair.human.resume`).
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
from sb3_cair.human.progress import new_history, no_teacher_reference, session_tracker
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
    parser.add_argument("--env", default=None, help="a registered env id (it must render rgb_array frames)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR",
                        help="go on with a session that ended or died, from its latest checkpoint, with its env, algo "
                        "and hyperparameters (-n: the total steps; default: the session's)")  # fmt: skip
    parser.add_argument("--checkpoint-every", type=int, default=1000, metavar="STEPS",
                        help="steps between the checkpoints --resume goes on from (and one at the end; 0: none)")  # fmt: skip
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
        if (args.env is None) == (args.resume is None):
            raise ValueError("give --env ENV_ID for a new session, or --resume RUN_DIR to go on with one.")
        if args.resume is not None and (args.hyperparams or args.conf_file):
            raise ValueError("--resume goes on with the session's own hyperparameters: -params and -conf do not apply.")
        if args.checkpoint_every < 0:
            raise ValueError(f"--checkpoint-every takes 0 (none) or a number of steps, got {args.checkpoint_every}.")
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
    ``received`` names the signal that ended it (Ctrl-C's is SIGINT). The handlers before are put back on exit.
    """

    SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))

    def __init__(self) -> None:
        self.received: str | None = None
        self._before: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.received is None:  # (a second signal while saving is left to the first's KeyboardInterrupt)
            self.received = signal.Signals(signum).name
            raise KeyboardInterrupt(self.received)

    def ended(self, error: BaseException) -> str | None:
        """
        The signal that ended the session by ``error``, or None where ``error`` is the program's own. A
        ``KeyboardInterrupt`` raised while C code runs can come out as that code's error: pygame drawing a
        BipedalWalker-v3 frame reports it as ``TypeError: invalid end_pos argument``.
        """
        return self.received or ("SIGINT" if isinstance(error, KeyboardInterrupt) else None)

    def __enter__(self) -> StopSignals:
        for signum in self.SIGNALS:
            self._before[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        for signum, handler in self._before.items():
            signal.signal(signum, handler)


def success_rate(successes: list[float]) -> float | None:
    """The mean of the episodes' successes, None where no episode has one (BipedalWalker-v3 reports none)."""
    known = [s for s in successes if np.isfinite(s)]
    return float(np.mean(known)) if known else None


def finite_or_none(value: Any) -> Any:
    """``value`` with every NaN or infinite float (at any depth of dicts and lists) as None: JSON has no NaN."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def live_status(model: Any, learner: Any, learning_starts: int) -> dict[str, Any]:
    """
    What the page shows of the learner, at every frame: CAIR's current trust (None before the policy is asked, and
    in an episode of Env's actor alone, where none is used), the updates per step made and asked (``learner``, a
    :class:`~sb3_cair.human.ConcurrentLearner`, or None inline), ``learning_starts``, and for CAIR with
    ``env_episode_share`` whether Env's actor acts this episode alone (``env_alone``; None for other learners).
    """
    trust = getattr(getattr(model, "policy", None), "last_trust", None)
    ratio = learner.stats()["updates_per_step"] if learner is not None else None
    asked = learner.updates_per_step if learner is not None else None
    episodes = getattr(model, "_env_episodes", None)  # (who acts in the episodes to come is drawn as each starts)
    alone = bool(episodes.acting[0]) if episodes is not None else None
    return {"trust": None if trust is None or alone else float(trust.mean()), "updates_per_step": ratio,
            "updates_per_step_asked": asked, "learning_starts": learning_starts, "env_alone": alone,
            "env_episode_share": model.env_episode_share if alone is not None else None}  # fmt: skip


def plan_session(args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any], str, int, int, Path]:
    """
    What a session runs (``args`` as :func:`parse_args` gives them): the resume point (None for a new session), the
    task's env, the hyperparameters, the policy, the total steps, the steps already made and the run folder (made
    for a new session). A refusal (SystemExit) leaves nothing behind.
    """
    point = None
    try:  # before anything is said or written: a refusal leaves nothing behind
        if args.resume is not None:
            from sb3_cair.human.resume import resume_point

            point = resume_point(args.resume)
            header = point["header"]
            args.env, args.algo, args.window, args.learner = (header[k] for k in ("env_id", "algo", "window", "learner"))
            args.seed = header.get("seed") if args.seed is None else args.seed
        task_env = make_env(args.env, args.frame_size)
    except ValueError as error:
        raise SystemExit(f"python -m sb3_cair.teach: error: {error}") from None
    params = hyperparameters(args.algo, args.env, args.conf_file, args.hyperparams) if point is None else {}
    entry_steps = params.pop("n_timesteps", 100_000) if point is None else point["header"].get("n_timesteps", 100_000)
    n_timesteps = int(args.n_timesteps if args.n_timesteps is not None else entry_steps)
    policy = params.pop("policy", "MlpPolicy")
    overridden = {override.partition(":")[0] for override in args.hyperparams}
    live_defaults = live_settings(args.algo, params, overridden, tuple(args.window)) if point is None else {}
    params.update(live_defaults)
    if live_defaults:
        print("Live-session settings (-params overrides them): "
              + ", ".join(f"{k}={v}" for k, v in live_defaults.items()), flush=True)  # fmt: skip
    done = point["num_timesteps"] if point is not None else 0
    if n_timesteps <= done:
        raise SystemExit(f"python -m sb3_cair.teach: error: the session has made {done} of its {n_timesteps} steps: "
                         "give -n with a larger total to go on.")  # fmt: skip
    if point is None:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir = Path(args.out) / f"{args.env}_{stamp}"
        run_dir.mkdir(parents=True, exist_ok=False)
    else:
        run_dir = Path(args.resume)
        print(f"Resuming {run_dir} from its checkpoint at step {done} (of {n_timesteps}).", flush=True)

    return point, task_env, params, policy, n_timesteps, done, run_dir


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before MuJoCo is imported
    args = parse_args(argv)
    from sb3_cair.common.checkpoints import load_latest_checkpoint
    from sb3_cair.human import FeedbackSource, HumanTeacher, SessionRecorder, load_session
    from sb3_cair.human.concurrent import ConcurrentLearner
    from sb3_cair.human.resume import CHECKPOINTS, PREFIX, LiveCheckpoint, sessions_of, sittings_history
    from sb3_cair.human.server import TeachingServer
    from sb3_cair.zoo import ALGORITHMS

    point, task_env, params, policy, n_timesteps, done, run_dir = plan_session(args)
    source = FeedbackSource(steps_per_second=args.steps_per_second, wait_for_start=not args.start_now, hold=args.hold)
    name = f"session-{len(sessions_of(run_dir)) + 1}.jsonl" if point is not None else "session.jsonl"
    recorder = SessionRecorder(run_dir / name, clock_start=source.clock(),
                               env_id=args.env, algo=args.algo, window=list(args.window),
                               steps_per_second=args.steps_per_second, seed=args.seed, learner=args.learner,
                               n_timesteps=n_timesteps, resumes_from=done,
                               hyperparameters={k: repr(v) for k, v in params.items()})  # fmt: skip
    holder: dict[str, Any] = {}

    def status() -> dict[str, Any]:
        return live_status(holder.get("model"), holder.get("learner"), starts)

    env = HumanTeacher(task_env, source, window=tuple(args.window), recorder=recorder, status=status)
    if point is None:
        model = ALGORITHMS[args.algo](policy, env, seed=args.seed, verbose=0, **params)
        history = new_history()
    else:
        model = load_latest_checkpoint(run_dir / CHECKPOINTS, env=env, name_prefix=PREFIX)
        history = point["history"]
        env.transitions, env.episode = done, len(history["episode_end_step"])  # (the steps numbered on)
        for record in history["episodes"]:
            source.add_episode(record)
    starts = int(model.learning_starts)
    short = short_session_warning(n_timesteps, starts)
    if short is not None:
        print(f"Warning: {short}", file=sys.stderr, flush=True)
    holder["model"] = model
    learner = None
    if args.learner == "thread":  # the page's choice of what to keep is read at every step
        learner = ConcurrentLearner(model, actor_late=lambda: env.lagging, hold=lambda: source.hold)
    holder["learner"] = learner
    checkpoint = LiveCheckpoint(args.checkpoint_every, run_dir, history, learner) if args.checkpoint_every else None
    callbacks = [session_tracker(history, status, source, env, model.feedback_key), *([checkpoint] if checkpoint else [])]

    reference = no_teacher_reference(args.env)  # (the page's live view, summary.json and summary.png)
    server = TeachingServer(source, host=args.host, port=args.port, allow_remote=args.listen_anywhere,
                            task=task_line(args.env), allowed_hosts=args.allowed_host,
                            single_teacher=args.single_teacher, saved_to=str(run_dir),
                            reference=reference)  # fmt: skip
    url = server.start()
    print(f"Teach at {url}  (keys: k / up = good, j / down = bad, t = toggle mode, c = clear, space = pause)", flush=True)
    if not args.start_now:
        print("The robot waits for you: open the page and press start (space).", flush=True)
    print(f"Saving to {run_dir} on exit (Ctrl-C stops early).", flush=True)
    interrupted: str | None = None
    ending = StopSignals()
    try:
        with ending:
            (learner or model).learn(n_timesteps - done, callback=callbacks, reset_num_timesteps=point is None)
    except (KeyboardInterrupt, Exception) as error:
        interrupted = ending.ended(error)
        if interrupted is None:
            raise
    finally:
        source.close()
        server.stop()
        env.close()  # records what the person did after the last step
        recorder.close()
        model.save(run_dir / "model")
        if checkpoint is not None and checkpoint.model is not None and model.num_timesteps > done:
            checkpoint.save_checkpoint()  # (the learner has stopped) a session that ended can go on as well
        sittings = []  # each sitting's session file, the step it went on from and the presses in it
        for path in sessions_of(run_dir):
            recorded = load_session(path)
            sittings.append({"session": path.name, "from_step": recorded.header.get("resumes_from", 0),
                             "presses": len(recorded.presses)})  # fmt: skip
        summary = {
            "env_id": args.env,
            "algo": args.algo,
            "steps": int(model.num_timesteps),
            "interrupted": interrupted is not None,
            "ended_by": interrupted or "the run's -n steps",
            "sittings": sittings,  # each sitting's session file and the step it went on from
            "presses": sum(sitting["presses"] for sitting in sittings),
            "presses_about_no_transition": recorder.dropped_presses,
            "feedback_steps": int(sum(v != 0 for v in history["feedback"])),
            "episodes": len(history["episode_end_step"]),
            "per_episode": history["episodes"],  # each episode's end step, return, success, credited signals, trust
            "no_teacher_reference": (reference or {}).get("source"),
            "success_rate_last_10": success_rate(history["episode_success"][-10:]),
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
            "files": [
                "model.zip",
                *(s["session"] for s in sittings),
                "summary.png",
                *(["checkpoints/"] if checkpoint else []),
            ],
        }
        summary = finite_or_none(summary)
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
        if history["step"]:
            summary_figure({**history, **sittings_history(run_dir)}, run_dir / "summary.png",
                           reference=reference)  # fmt: skip
        print(f"Saved {run_dir}: {json.dumps(summary)}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
