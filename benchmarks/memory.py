"""
Resident memory of a long CAIR run: flat once the replay buffers are full?

CAIR trains on Pendulum-v1 with ``PendulumTeacher`` for ``--steps`` steps, with buffers small
enough to fill several times over (Env ``--buffer-size``, Teach ``--teach-buffer-size``), 64x64 networks and one
torch thread; the process's resident set size (``VmRSS`` of ``/proc/self/status``) is read every
``--every`` steps. NumPy allocates the buffers at once but the pages are resident only once written, so memory
grows until both buffers are full and must be flat after: the report gives the growth from the step where both
were full to the end (bytes, and per 1,000 steps).

    python benchmarks/memory.py --steps 30000 --out benchmarks/results/memory.json
"""

from __future__ import annotations

import argparse
import gc
import sys

import numpy as np
from _common import code_version, write_result


def rss_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status (this measurement needs Linux)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--every", type=int, default=500)
    parser.add_argument("--buffer-size", type=int, default=5_000)
    parser.add_argument("--teach-buffer-size", type=int, default=2_000)
    parser.add_argument("--out", default="benchmarks/results/memory.json")
    args = parser.parse_args(argv)

    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cair import CAIR
    from sb3_cair.teachers import PendulumTeacher

    th.set_num_threads(1)
    samples: list[dict[str, int]] = []

    class Sample(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.every == 0:
                gc.collect()
                model = self.model
                samples.append(
                    dict(
                        step=self.num_timesteps,
                        rss=rss_bytes(),
                        env_full=int(model.replay_buffer.full),
                        teach_full=int(model.teach_buffer.full),
                    )
                )
            return True

    model = CAIR(
        "MlpPolicy",
        PendulumTeacher(gym.make("Pendulum-v1")),
        buffer_size=args.buffer_size,
        teach_buffer_size=args.teach_buffer_size,
        learning_starts=200,
        batch_size=64,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
    )
    model.learn(args.steps, callback=Sample())
    full = [s for s in samples if s["env_full"] and s["teach_full"]]
    result = dict(
        command="python benchmarks/memory.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        code=code_version(),
        steps=args.steps,
        buffer_size=args.buffer_size,
        teach_buffer_size=args.teach_buffer_size,
        samples=samples,
    )
    if len(full) >= 2:
        first, last = full[0], full[-1]
        steps = np.array([s["step"] for s in full], dtype=float)
        rss = np.array([s["rss"] for s in full], dtype=float)
        slope = float(np.polyfit(steps, rss, 1)[0]) if len(full) > 2 else 0.0
        result.update(
            both_full_at_step=first["step"],
            rss_when_full_mib=first["rss"] / 2**20,
            rss_at_end_mib=last["rss"] / 2**20,
            growth_after_full_mib=(last["rss"] - first["rss"]) / 2**20,
            growth_per_1000_steps_kib=slope * 1000 / 1024,
            rss_max_after_full_mib=float(rss.max()) / 2**20,
        )
    else:
        result.update(both_full_at_step=None, note="the buffers never both filled: raise --steps")
    show = [k for k in ("both_full_at_step", "rss_when_full_mib", "rss_at_end_mib", "growth_after_full_mib",
                        "growth_per_1000_steps_kib") if k in result]  # fmt: skip
    write_result(args.out, result, show)


if __name__ == "__main__":
    main()
