"""
Does the live teaching pace hold while CAIR learns? The shipped CAIR entry of each task (learning from step 100 on)
trained live through ``HumanTeacher`` with the page open in a headless chromium (Playwright) that displays every
frame and acknowledges it, at each pace asked, with the updates inline (SB3's loop: the robot waits for each batch
of updates) and in a learner thread (:class:`sb3_cair.human.concurrent.ConcurrentLearner`): the achieved env steps
per second while learning, the step intervals over 0.25 s (visible freezes), the updates per step, and the frame
latency (published by the training loop -> displayed by the page), one torch thread.

    python benchmarks/teach_pace.py --out benchmarks/results/teach_pace_learner.json

Needs Debian's chromium (apt-get install chromium) and the tests extra (playwright).
"""

from __future__ import annotations

import argparse
import os
import shutil
import threading
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from _common import write_result


def measure(env_id: str, pace: float, steps: int, learning_starts: int, learner: str, frame_size: int | None) -> dict:
    import torch
    from playwright.sync_api import sync_playwright
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cair import CAIR
    from sb3_cair.human import FeedbackSource, HumanTeacher
    from sb3_cair.human.concurrent import ConcurrentLearner, default_updates_per_step
    from sb3_cair.human.server import TeachingServer
    from sb3_cair.teach import hyperparameters, live_frame_size, make_env

    torch.set_num_threads(1)
    params = hyperparameters("cair", env_id, None, [f"learning_starts:{learning_starts}"])
    params.pop("n_timesteps", None)
    policy = params.pop("policy")
    source = FeedbackSource(steps_per_second=pace)
    env = HumanTeacher(make_env(env_id, frame_size), source)
    model = CAIR(policy, env, seed=0, **params)
    concurrent = ConcurrentLearner(model, actor_late=lambda: env.lagging) if learner == "thread" else None
    stamps: list[float] = []

    class Stamp(BaseCallback):
        def _on_step(self) -> bool:
            stamps.append(time.perf_counter())
            return True

    server = TeachingServer(source)
    url = server.start()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
        page = browser.new_page()
        page.goto(url)
        worker = threading.Thread(target=lambda: (concurrent or model).learn(steps, callback=Stamp()))
        worker.start()
        while worker.is_alive():
            page.wait_for_timeout(200)  # the page runs its own loop; keep the browser serviced
        shown = page.evaluate("window.teachingPage.frames")
        browser.close()
    server.stop()
    env.close()
    learning = np.diff(np.asarray(stamps[learning_starts + 10 :]))
    latencies = np.asarray(source.frame_latencies) * 1000
    achieved = float(1.0 / learning.mean())
    stats = concurrent.stats() if concurrent is not None else None
    return {
        "env_id": env_id,
        "frame_size": frame_size or live_frame_size(env_id) or "the env's own",
        "learner": learner,
        "pace_asked": pace,
        "steps": steps,
        "entry": f"train_freq {model.train_freq.frequency}, gradient_steps {params.get('gradient_steps', 1)}",
        "achieved_steps_per_second_while_learning": achieved,
        "within_10_percent": bool(abs(achieved - pace) <= 0.1 * pace),
        "step_interval_ms_p95": float(np.percentile(learning, 95) * 1000),
        "step_interval_ms_max": float(learning.max() * 1000),
        "frame_gaps_over_250ms": int((learning > 0.25).sum()),
        "updates": int(model._n_updates),
        # inline, SB3's loop makes exactly the entry's updates per step
        "updates_per_step": stats["updates_per_step"] if stats else default_updates_per_step(model),
        "updates_per_step_asked": stats["updates_per_step_asked"] if stats else None,
        "seconds_per_update": stats["seconds_per_update"] if stats else None,
        "learner_gave_way": stats["gave_way"] if stats else None,
        "session_pace_reported": env.session_pace,
        "frames_shown_by_the_page": int(shown),
        "frame_latency_ms": {
            "median": float(np.median(latencies)),
            "p95": float(np.percentile(latencies, 95)),
            "max": float(latencies.max()),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["BipedalWalker-v3", "RobotPushMulti-v0"])
    parser.add_argument("--paces", type=float, nargs="+", default=[10.0, 25.0])
    parser.add_argument("--learners", nargs="+", choices=("thread", "inline"), default=["inline", "thread"])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--learning-starts", type=int, default=100)
    parser.add_argument("--frame-size", type=int, default=None, help="as teach's --frame-size (default: its default)")
    parser.add_argument("--other-jobs", default="", help="what else ran on the machine, for the record")
    parser.add_argument("--out", default="benchmarks/results/teach_pace_learner.json")
    args = parser.parse_args()
    rows = {}
    for env_id in args.envs:
        for pace in args.paces:
            for learner in args.learners:
                name = f"{env_id} {pace:g} steps/s {learner}"
                rows[name] = measure(env_id, pace, args.steps, args.learning_starts, learner, args.frame_size)
                print(name, rows[name], flush=True)
    result = {
        "command": f"python benchmarks/teach_pace.py --envs {' '.join(args.envs)} --paces "
        f"{' '.join(f'{p:g}' for p in args.paces)} --learners {' '.join(args.learners)} --steps {args.steps} "
        f"--learning-starts {args.learning_starts}"
        + (f" --frame-size {args.frame_size}" if args.frame_size else "")
        + f" --out {args.out}",
        "setting": "CAIR, the shipped cair.yml entry of each env, learning from step 100, the page open in headless "
        "chromium, one torch thread; thread: sb3_cair.human.concurrent.ConcurrentLearner, inline: SB3's loop",
        "other_jobs": args.other_jobs,
        "rows": rows,
        "load_average_at_end": os.getloadavg(),
    }
    write_result(args.out, result, ["rows"])


if __name__ == "__main__":
    main()
