"""
A trained-network oracle for Robot Push Multi: an MLP distilled from the scripted expert by DAgger, since the
paper's "perfect oracle" is a trained agent (a smooth policy), not a switching controller.

    python benchmarks/distill_oracle.py --out benchmarks/results/oracle_net/oracle.pt

Round 0 labels states visited by a policy that is half uniform-random, half the expert with Gaussian noise
(0.3); every later round labels the states the current network visits (with the same noise on a quarter of the
steps), adds them to the data and refits the network from scratch. The network (``--net-arch``, inputs
standardized, tanh output) is fit by MSE to the expert's actions. Measured and written next to the model
(``oracle.json``): per round the labels so far, the network's task success at the episode's end over
``--episodes`` seeded episodes (resets 20_000, 20_001, ...), the share of those episodes that bring the ball to a
goal at any time, and its smoothness (mean |a_t - a_(t-1)| per dimension along its own trajectories), next to
the scripted expert's. Load it with :func:`load_oracle` (a callable ``obs -> action``), e.g. for
``OracleTeacher(env, policy=load_oracle(path))`` or ``benchmarks/teach_learning.py --teacher oracle-net``. The package
ships the network this made (``sb3_cair/teachers/data/robot_push_multi_oracle.pt``, the same file as
``results/oracle_net/oracle.pt``): the oracle teachers take it as ``policy="distilled"``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from _common import write_result

from sb3_cair.teachers.distilled import DistilledOracle, build_net

EVAL_SEED = 20_000


def fit(obs: np.ndarray, actions: np.ndarray, net_arch: list[int], steps: int, seed: int) -> DistilledOracle:
    import torch as th

    th.manual_seed(seed)
    mean, std = obs.mean(axis=0), obs.std(axis=0) + 1e-6
    net = build_net(obs.shape[1], actions.shape[1], net_arch)
    x = th.as_tensor((obs - mean) / std, dtype=th.float32)
    y = th.as_tensor(actions, dtype=th.float32)
    optimizer = th.optim.Adam(net.parameters(), lr=1e-3)
    generator = th.Generator().manual_seed(seed)
    for _ in range(steps):
        index = th.randint(len(x), (min(256, len(x)),), generator=generator)
        loss = ((net(x[index]) - y[index]) ** 2).sum(dim=1).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return DistilledOracle(net, mean.astype(np.float32), std.astype(np.float32), net_arch)


def collect(env: Any, act: Any, expert: Any, n: int, rng: np.random.Generator, noisy_frac: float, seed: int) -> np.ndarray:
    """``n`` states visited acting ``act`` (with expert-noise mixing), episodes reset from ``seed``."""
    states = []
    obs, _ = env.reset(seed=seed)
    episode = 0
    while len(states) < n:
        states.append(obs)
        action = act(obs)
        if rng.random() < noisy_frac:
            action = np.clip(expert(obs) + rng.normal(0, 0.3, 2), -1, 1)
        obs, _, terminated, truncated, _ = env.step(np.asarray(action, dtype=np.float32))
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=seed + episode)
    return np.array(states, dtype=np.float32)


def evaluate(env: Any, act: Any, episodes: int) -> dict[str, float]:
    successes, reached, jerk = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + episode)
        done, previous, ever = False, None, False
        while not done:
            action = np.asarray(act(obs), dtype=np.float32)
            if previous is not None:
                jerk.append(np.abs(action - previous))
            previous = action
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            ever = ever or env.unwrapped.push_state().goal_index is not None
        successes.append(float(info["is_success"]))
        reached.append(float(ever))
    return {
        "success_end": float(np.mean(successes)),
        "ever_at_goal_frac": float(np.mean(reached)),
        "mean_abs_action_change": float(np.mean(jerk)),
    }


def load_oracle(path: Path | str) -> DistilledOracle:
    """Load what ``distill_oracle.py`` saved (:meth:`sb3_cair.teachers.distilled.DistilledOracle.load`)."""
    return DistilledOracle.load(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--labels-per-round", type=int, default=4000)
    parser.add_argument("--fit-steps", type=int, default=4000)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/oracle_net/oracle.pt"))
    args = parser.parse_args(argv)

    import gymnasium as gym
    import torch as th

    import sb3_cair.envs  # noqa: F401
    from sb3_cair.envs.expert import RobotPushMultiExpert

    th.set_num_threads(1)
    rng = np.random.default_rng(args.seed)
    env = gym.make("RobotPushMulti-v0")
    expert = RobotPushMultiExpert()
    expert_eval = evaluate(env, expert, args.episodes)
    print(f"scripted expert: {expert_eval}")

    def random_act(obs: Any) -> np.ndarray:
        return rng.uniform(-1, 1, 2)

    states = collect(env, random_act, expert, args.labels_per_round, rng, 0.5, args.seed * 1000)
    data_obs, data_act = states, expert(states)
    rounds, best = [], None
    for k in range(args.rounds):
        oracle = fit(data_obs, data_act, args.net_arch, args.fit_steps, args.seed + k)
        result = {"round": k, "labels": len(data_obs), **evaluate(env, oracle, args.episodes)}
        rounds.append(result)
        print(result, flush=True)
        if best is None or result["success_end"] >= best[0]["success_end"]:
            best = (result, oracle)
        if k + 1 < args.rounds:
            states = collect(env, oracle, expert, args.labels_per_round, rng, 0.25, args.seed * 1000 + 100 * (k + 1))
            data_obs = np.concatenate([data_obs, states])
            data_act = np.concatenate([data_act, expert(states)])
    assert best is not None
    best[1].save(args.out)
    command = "python benchmarks/distill_oracle.py " + " ".join(argv if argv is not None else __import__("sys").argv[1:])
    write_result(
        str(args.out.with_suffix(".json")),
        {
            "command": command,
            "kept_round": best[0],
            "scripted_expert": expert_eval,
            "rounds": rounds,
            "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        },
        ["kept_round", "scripted_expert"],
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
