"""
What CAIR's second learner costs: CAIR and SB3's SAC trained in the same process, interleaved, on the same env
(Robot Push Multi with the push teacher, which SAC ignores), with the same networks, batch, learning rate and
updates (one gradient step per env step each learner), one torch thread.

    python benchmarks/step_cost.py --repeats 7 --steps 500 --out benchmarks/results/step_cost.json

With a sparse teacher (the push teacher speaking on a random 20% of steps, ``SparseFeedback(prob=0.2)``) two more
CAIR variants are timed in the same interleaved loop: ``cair-sparse`` (Teach still updates on every step, the
paper's schedule) and ``cair-sparse-utd1`` (``teach_updates_per_feedback=1``: one Teach update per feedback).

With ``--suite tamer``, the discrete-action learners of the DQN-TAMER comparison instead, in the same way: SB3's
DQN, DQN-TAMER (the perfect oracle on 10% of the steps, and on every step), Deep TAMER (the oracle on 10% of the steps)
on RobotPushMulti-Discrete-v0, beside SAC and CAIR (push teacher) on RobotPushMulti-v0; DQN's settings are the shipped
YAML's (a gradient step per env step, in fours), the networks, batch and learning rate as above:

    python benchmarks/step_cost.py --suite tamer --repeats 5 --steps 400 --out benchmarks/results/step_cost_tamer.json

Reports the wall time per env step of each (after ``learning_starts``), the ratio of each variant to SAC per
repeat and its median, the parameter counts, the replay buffers' allocated bytes, and the peak resident memory of each
algorithm trained alone in a fresh subprocess for ``--memory-steps`` steps with the shipped buffer sizes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
from _common import write_result

COMMON = dict(learning_rate=1e-3, batch_size=256, learning_starts=256, train_freq=1, gradient_steps=1, tau=0.005,
              gamma=0.99, policy_kwargs=dict(net_arch=[256, 256]), seed=0)  # fmt: skip


VARIANTS = ("sac", "cair", "cair-sparse", "cair-sparse-utd1")
TAMER_VARIANTS = ("sac", "cair", "dqn", "dqn-tamer", "dqn-tamer-superhuman", "deep-tamer")
# The DQN family's shipped settings (hyperparams/dqn.yml, dqn_tamer.yml) that differ from COMMON.
DQN_COMMON = dict(learning_rate=1e-3, batch_size=256, learning_starts=256, train_freq=4, gradient_steps=4,
                  target_update_interval=250, gamma=0.99, policy_kwargs=dict(net_arch=[256, 256]), seed=0)  # fmt: skip


def make_discrete(algo: str, buffer_size: int):
    import gymnasium as gym
    from stable_baselines3 import DQN

    from sb3_cair import DQNTAMER, DeepTAMER
    from sb3_cair.teachers import DiscreteOracleTeacher, SparseFeedback

    env = DiscreteOracleTeacher(gym.make("RobotPushMultiDiscrete-v0"))
    if algo != "dqn-tamer-superhuman":
        env = SparseFeedback(env, prob=0.1)
    env.reset(seed=0)
    if algo == "dqn":
        return DQN("MlpPolicy", env, buffer_size=buffer_size, **DQN_COMMON)
    if algo == "deep-tamer":
        return DeepTAMER("MlpPolicy", env, **{k: v for k, v in DQN_COMMON.items() if k == "policy_kwargs" or k == "seed"})
    return DQNTAMER("MlpPolicy", env, buffer_size=buffer_size, **DQN_COMMON)


def make(algo: str, buffer_size: int):
    import gymnasium as gym
    from stable_baselines3 import SAC

    import sb3_cair  # noqa: F401
    from sb3_cair import CAIR
    from sb3_cair.teachers import PushTeacher, SparseFeedback

    env = PushTeacher(gym.make("RobotPushMulti-v0"))
    if algo == "sac":
        return SAC("MlpPolicy", env, buffer_size=buffer_size, **COMMON)
    extra = {}
    if algo.startswith("cair-sparse"):
        env = SparseFeedback(env, prob=0.2)
        env.reset(seed=0)
    if algo == "cair-sparse-utd1":
        extra["teach_updates_per_feedback"] = 1.0
    return CAIR("MlpPolicy", env, buffer_size=buffer_size, teach_buffer_size=min(buffer_size, 100_000), **COMMON, **extra)


def buffer_bytes(model) -> int:
    buffers = [model.replay_buffer] + [getattr(model, name) for name in ("teach_buffer", "h_buffer") if hasattr(model, name)]
    return int(sum(v.nbytes for b in buffers for v in vars(b).values() if isinstance(v, np.ndarray)))


def _peak_rss_mib() -> float:
    """This process's peak resident memory (VmHWM: unlike ru_maxrss, not inherited from the parent)."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 1024


def memory_only(algo: str, steps: int) -> None:
    import torch

    torch.set_num_threads(1)
    import sb3_cair.envs.robot_push_multi  # noqa: F401  (imports MuJoCo, so the baseline below includes it)

    before_mib = _peak_rss_mib()
    model = (make if algo in VARIANTS else make_discrete)(algo, buffer_size=1_000_000)
    model.learn(steps)
    peak = {"peak_rss_mib": round(_peak_rss_mib(), 1), "peak_rss_before_model_mib": round(before_mib, 1)}
    print(json.dumps({"algo": algo, **peak, "buffer_bytes_allocated": buffer_bytes(model)}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=500, help="env steps per timed repeat")
    parser.add_argument("--memory-steps", type=int, default=2000)
    parser.add_argument("--out", default="benchmarks/results/step_cost.json")
    parser.add_argument("--suite", choices=["cair", "tamer"], default="cair", help="cair: CAIR's variants; tamer: DQN-TAMER's")
    parser.add_argument("--memory-only", choices=[*VARIANTS, *TAMER_VARIANTS], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_only:
        memory_only(args.memory_only, args.memory_steps)
        return

    import torch

    torch.set_num_threads(1)
    variants = VARIANTS if args.suite == "cair" else TAMER_VARIANTS
    models = {name: (make if name in VARIANTS else make_discrete)(name, 100_000) for name in variants}
    for model in models.values():
        model.learn(1500)  # past learning_starts; Teach has its batch (also with the sparse teacher)
    per_step: dict[str, list[float]] = {name: [] for name in variants}
    for repeat in range(args.repeats):
        order = list(variants) if repeat % 2 == 0 else list(reversed(variants))
        for name in order:
            start = time.perf_counter()
            models[name].learn(args.steps, reset_num_timesteps=False)
            per_step[name].append((time.perf_counter() - start) / args.steps)
    ratios = {
        name: [c / s for c, s in zip(per_step[name], per_step["sac"], strict=True)] for name in variants if name != "sac"
    }
    memory = {}
    for name in ("sac", "cair") if args.suite == "cair" else ("dqn", "dqn-tamer"):
        out = subprocess.run(
            [sys.executable, __file__, "--memory-only", name, "--memory-steps", str(args.memory_steps)],
            capture_output=True, text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"},
        )  # fmt: skip
        memory[name] = json.loads(out.stdout.strip().splitlines()[-1])
    load = os.getloadavg()
    result = {
        "command": f"python benchmarks/step_cost.py --suite {args.suite} --repeats {args.repeats} --steps {args.steps} "
        f"--memory-steps {args.memory_steps}",
        "seconds_per_step_median": {k: float(np.median(v)) for k, v in per_step.items()},
        "seconds_per_step_all": per_step,
        "ratio_cair_over_sac_median": float(np.median(ratios["cair"])),
        "ratio_cair_over_sac_all": ratios["cair"],
        "ratio_over_sac_median": {name: float(np.median(r)) for name, r in ratios.items()},
        "ratio_over_sac_all": ratios,
        "teach_updates": {name: int(m._teach_n_updates) for name, m in models.items() if hasattr(m, "_teach_n_updates")},
        "h_updates": {name: int(m._h_n_updates) for name, m in models.items() if hasattr(m, "_h_n_updates")},
        "parameters": {k: int(sum(p.numel() for p in m.policy.parameters())) for k, m in models.items()},
        "memory": memory,
        "settings": {k: str(v) for k, v in COMMON.items()}
        | {"torch_threads": 1, "env": "RobotPushMulti-v0 + PushTeacher"}
        | ({"dqn_family": {k: str(v) for k, v in DQN_COMMON.items()}} if args.suite == "tamer" else {}),
        "load_average_at_end": load,
    }
    write_result(args.out, result, ["seconds_per_step_median", "ratio_over_sac_median", "parameters", "memory"])


if __name__ == "__main__":
    main()
