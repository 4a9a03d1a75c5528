"""
Does the live teaching pace hold? The shipped CAIR (cair.yml's Robot Push Multi entry, learning from step 100 on)
trained live through ``HumanTeacher`` with the page open in a headless chromium (Playwright) that displays every
frame and acknowledges it, at each pace asked: the achieved env steps per second (while CAIR learns) and the frame
latency (published by the training loop -> displayed by the page, through the websocket), one torch thread; and
what rendering, encoding and publishing a frame costs the loop.

    python benchmarks/teach_pace.py --paces 10 25 --steps 500 --out benchmarks/results/teach_pace.json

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


def measure(pace: float, steps: int, learning_starts: int) -> dict:
    import torch
    from playwright.sync_api import sync_playwright
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cair import CAIR
    from sb3_cair.human import FeedbackSource, HumanTeacher
    from sb3_cair.human.server import TeachingServer
    from sb3_cair.teach import hyperparameters, make_env

    torch.set_num_threads(1)
    params = hyperparameters("cair", "RobotPushMulti-v0", None, [f"learning_starts:{learning_starts}"])
    params.pop("n_timesteps", None)
    policy = params.pop("policy")
    source = FeedbackSource(steps_per_second=pace)
    env = HumanTeacher(make_env("RobotPushMulti-v0"), source)
    model = CAIR(policy, env, seed=0, **params)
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
        worker = threading.Thread(target=lambda: model.learn(steps, callback=Stamp()))
        worker.start()
        while worker.is_alive():
            page.wait_for_timeout(200)  # the page runs its own loop; keep the browser serviced
        shown = page.evaluate("window.teachingPage.frames")
        browser.close()
    server.stop()
    started = time.perf_counter()
    for _ in range(50):  # what showing a frame costs the training loop
        env._show(None)
    show_ms = (time.perf_counter() - started) / 50 * 1000
    env.close()
    learning = np.diff(np.asarray(stamps[learning_starts + 10 :]))
    latencies = np.asarray(source.frame_latencies) * 1000
    return {
        "pace_asked": pace,
        "steps": steps,
        "achieved_steps_per_second_while_learning": float(1.0 / learning.mean()),
        "step_interval_ms_p95": float(np.percentile(learning, 95) * 1000),
        "render_encode_publish_ms": float(show_ms),
        "frames_published": steps + 1 + steps // 100,
        "frames_shown_by_the_page": int(shown),
        "frame_latency_ms": {
            "median": float(np.median(latencies)),
            "p95": float(np.percentile(latencies, 95)),
            "max": float(latencies.max()),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--paces", type=float, nargs="+", default=[10.0, 25.0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--learning-starts", type=int, default=100)
    parser.add_argument("--out", default="benchmarks/results/teach_pace.json")
    args = parser.parse_args()
    rows = {}
    for pace in args.paces:
        rows[f"{pace:g} steps/s"] = measure(pace, args.steps, args.learning_starts)
        print(rows[f"{pace:g} steps/s"], flush=True)
    result = {
        "command": f"python benchmarks/teach_pace.py --paces {' '.join(f'{p:g}' for p in args.paces)} --steps {args.steps} "
        f"--learning-starts {args.learning_starts} --out {args.out}",
        "setting": "CAIR, cair.yml RobotPushMulti-v0 entry (256x256, batch 256), top view 480x480 JPEG, one torch thread",
        "rows": rows,
        "load_average_at_end": os.getloadavg(),
    }
    write_result(args.out, result, ["rows"])


if __name__ == "__main__":
    main()
