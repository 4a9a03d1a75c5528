"""
What the DQN-TAMER and Deep TAMER cells' feedback model learned: for each finished cell of the ``tamer`` profile,
its final model's ``H`` and its greedy actions on the states of the discrete expert's own rollouts (episodes seeded
1000-1019, which no cell trained on), scored against the discrete expert (the perfect oracle's rule: +1 iff the
action is the expert's). Chance is 1/17 for a uniform choice; the expert takes "stay" (action 0) on about half of
these states (once the ball is at a goal).

    python benchmarks/tamer_diagnose.py benchmarks/results/quick --out benchmarks/results/tamer/diagnose.json
    python benchmarks/tamer_diagnose.py benchmarks/results/quick --task rpmb --out benchmarks/results/tamer/diagnose_b.json

``--task rpmb``: the cells of reading B (``RobotPushMultiReachDiscrete-v0``, the ``tamer-reach`` profile). Each
cell is also scored on the states it visits itself: its final model acting as its evaluations act
(deterministically) from the same seeded resets. There the chance level is the majority-class guess, the share of
those states on which the expert takes its most frequent action, reported beside H's agreement with the expert.
The rows taught by the distilled oracle (``dqn-tamer-distilled*``) are scored against their own oracle's rule (the
nearest table entry to the network's action) on both sets of states.

Needs the cells' models (``logs/*/*/<env>.zip``, not committed). With ``--fit-check``, also whether ``H`` can learn
the oracle's rule from the best data a teacher can give here: DQN-TAMER with uniformly random actions (epsilon 1, Q
never trained) and the oracle on every step, ``--fit-steps`` steps, H's agreement with the expert every 1,000 steps,
for each ``--fit-lr``:

    python benchmarks/tamer_diagnose.py benchmarks/results/quick --fit-check --fit-lr 1e-4 1e-3

With ``--offline-check``, the same data collected for 20,000 steps (the feedback buffer keeps the last 10,000
labels), then H fitted to it offline for ``--offline-epochs`` epochs (batches of 256, Adam 1e-3): whether more
gradient steps on those labels would do.
"""

from __future__ import annotations

import argparse
import glob
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from _common import write_result

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair import DQNTAMER, DeepTAMER
from sb3_cair.envs import DiscreteRobotPushMultiExpert
from sb3_cair.teachers import DiscreteOracleTeacher

ROWS = {"dqn-tamer": DQNTAMER, "dqn-tamer-superhuman": DQNTAMER, "dqn-tamer-pg": DQNTAMER, "deep-tamer": DeepTAMER}
ROWS |= {f"{row}-options": cls for row, cls in ROWS.items()}  # the rows with the three options of sb3_cair.tamer
ROWS |= {"dqn-tamer-distilled": DQNTAMER, "dqn-tamer-distilled-superhuman": DQNTAMER}  # taught by the distilled net
ENV_IDS = {"rpm": "RobotPushMultiDiscrete-v0", "rpmb": "RobotPushMultiReachDiscrete-v0"}


def agreement(model: DQNTAMER, states: np.ndarray, actions: np.ndarray) -> dict[str, float]:
    """How ``model``'s H and greedy actions agree with the expert's ``actions`` on ``states``."""
    h = model.feedback_model(states)
    hits, moves = h.argmax(axis=1) == actions, actions != 0
    return {
        "h_argmax_is_expert": float(np.mean(hits)),
        "h_argmax_is_expert_where_expert_moves": float(np.mean(hits[moves])) if moves.any() else float("nan"),
        "acted_is_expert": float(np.mean(model.predict(states, deterministic=True)[0] == actions)),
        "majority_class_share": float(np.bincount(actions).max() / len(actions)),
        "h_of_expert_action_mean": float(h[np.arange(len(actions)), actions].mean()),
        "h_of_other_actions_mean": float((h.sum(axis=1) - h[np.arange(len(actions)), actions]).mean() / (h.shape[1] - 1)),
    }  # fmt: skip


def oracle_for(row: str, env: gym.Env) -> Callable[[np.ndarray], int]:
    """The rule the row's teacher approves by: the discrete expert, or the distilled network's nearest table entry."""
    return DiscreteOracleTeacher(env, policy="distilled" if "distilled" in row else None).oracle_action


def labelled_states(
    env: gym.Env, act: Callable[[np.ndarray], int], label: Callable[[np.ndarray], int] | None, episodes: int, first_seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """The states visited acting ``act`` from resets ``first_seed``, ``first_seed + 1``, ..., and ``label``'s action
    in each (``None``: the action taken there)."""
    states, labels = [], []
    for seed in range(first_seed, first_seed + episodes):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            action = int(act(obs))
            states.append(obs)
            labels.append(action if label is None else int(label(obs)))
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return np.asarray(states, dtype=np.float32), np.asarray(labels)


def own_states(model: DQNTAMER, env_id: str, episodes: int, first_seed: int, row: str = "") -> tuple[np.ndarray, np.ndarray]:
    """The states ``model`` visits acting deterministically (as its evaluations) from seeded resets, and the
    action of the row's oracle in each."""
    env = gym.make(env_id)

    def act(obs: np.ndarray) -> int:
        return int(model.predict(obs, deterministic=True)[0])

    return labelled_states(env, act, oracle_for(row, env), episodes, first_seed)


def expert_states(episodes: int, first_seed: int, env_id: str = "RobotPushMultiDiscrete-v0") -> tuple[np.ndarray, np.ndarray]:
    """The discrete expert's own states from seeded resets, and its action in each."""
    env = gym.make(env_id)
    return labelled_states(env, DiscreteRobotPushMultiExpert(env), None, episodes, first_seed)


def fit_check(states: np.ndarray, actions: np.ndarray, steps: int, lr: float) -> list[dict]:
    from sb3_cair.teachers import DiscreteOracleTeacher

    env = DiscreteOracleTeacher(gym.make("RobotPushMultiDiscrete-v0"))
    model = DQNTAMER("MlpPolicy", env, h_learning_rate=lr, learning_starts=10**9, exploration_initial_eps=1.0,
                     exploration_final_eps=1.0, policy_kwargs=dict(net_arch=[256, 256]), seed=0)  # fmt: skip
    curve = []
    for _ in range(steps // 1000):
        model.learn(1000, reset_num_timesteps=False)
        h = model.feedback_model(states)
        n = model.h_buffer.size()
        curve.append({
            "steps": int(model.num_timesteps),
            "h_argmax_is_expert": float(np.mean(h.argmax(axis=1) == actions)),
            "approved_share_of_labels": float(np.mean(model.h_buffer.rewards[:n] > 0)),
        })  # fmt: skip
        print("fit check", lr, curve[-1], flush=True)
    return curve


def offline_check(states: np.ndarray, actions: np.ndarray, epochs: int) -> list[dict]:
    from sb3_cair.teachers import DiscreteOracleTeacher

    env = DiscreteOracleTeacher(gym.make("RobotPushMultiDiscrete-v0"))
    model = DQNTAMER("MlpPolicy", env, learning_starts=10**9, exploration_initial_eps=1.0, exploration_final_eps=1.0,
                     h_train_freq=10**6, policy_kwargs=dict(net_arch=[256, 256]), seed=0)  # fmt: skip
    model.learn(20_000)
    n = model.h_buffer.size()
    obs = torch.as_tensor(model.h_buffer.observations[:n, 0])
    act = torch.as_tensor(model.h_buffer.actions[:n, 0]).long().reshape(-1, 1)
    target = torch.as_tensor(model.h_buffer.rewards[:n, 0])
    optimizer = torch.optim.Adam(model.h_net.parameters(), lr=1e-3)
    curve = []
    for epoch in range(1, epochs + 1):
        order = torch.randperm(n)
        losses = []
        for start in range(0, n, 256):
            batch = order[start : start + 256]
            loss = ((torch.gather(model.h_net(obs[batch]), 1, act[batch]).flatten() - target[batch]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
        if epoch % 10 == 0:
            with torch.no_grad():
                best = model.h_net(torch.as_tensor(states)).numpy().argmax(axis=1)
            curve.append({
                "epoch": epoch,
                "training_loss": float(np.mean(losses)),
                "h_argmax_is_expert": float(np.mean(best == actions)),
                "h_argmax_is_expert_where_expert_moves": float(np.mean((best == actions)[actions != 0])),
                "labels": int(n),
                "approved_share_of_labels": float(np.mean(target.numpy() > 0)),
            })  # fmt: skip
            print("offline check", curve[-1], flush=True)
    return curve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", help="the folder holding the rpm/<row>/seed_<n> cells, e.g. benchmarks/results/quick")
    parser.add_argument("--task", choices=sorted(ENV_IDS), default="rpm", help="rpm: reading A; rpmb: reading B")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--out", default="benchmarks/results/tamer/diagnose.json")
    parser.add_argument("--fit-check", action="store_true")
    parser.add_argument("--fit-steps", type=int, default=6000)
    parser.add_argument("--fit-lr", type=float, nargs="+", default=[1e-4, 1e-3])
    parser.add_argument("--offline-check", action="store_true")
    parser.add_argument("--offline-epochs", type=int, default=60)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env_id = ENV_IDS[args.task]
    states, actions = expert_states(args.episodes, args.first_seed, env_id)
    rows: dict[str, dict] = {}
    # the rule each row is scored against, on the expert's states: the expert's own actions, or the distilled net's
    distilled = oracle_for("distilled", gym.make(env_id))
    targets = {False: actions, True: np.array([distilled(s) for s in states])}
    for row, cls in ROWS.items():
        for path in sorted(glob.glob(str(Path(args.results) / args.task / row / "seed_*" / "logs" / "*" / "*" / "*.zip"))):
            if Path(path).name != f"{env_id}.zip":
                continue
            seed = Path(path).parts[-5]
            model = cls.load(path, buffer_size=1, h_buffer_size=1)
            own = own_states(model, env_id, args.episodes, args.first_seed, row)
            rows[f"{row}/{seed}"] = {
                **agreement(model, states, targets["distilled" in row]),
                "alpha_h_at_end": model.alpha_h,
                "own_states": {"states": len(own[0]), **agreement(model, *own)},
            }
            print(row, seed, rows[f"{row}/{seed}"], flush=True)
    fit = {f"{lr:g}": fit_check(states, actions, args.fit_steps, lr) for lr in args.fit_lr} if args.fit_check else {}
    offline = offline_check(states, actions, args.offline_epochs) if args.offline_check else []
    fit_flags = f" --fit-check --fit-steps {args.fit_steps} --fit-lr {' '.join(f'{lr:g}' for lr in args.fit_lr)}"
    fit_flags = (fit_flags if args.fit_check else "") + (
        f" --offline-check --offline-epochs {args.offline_epochs}" if args.offline_check else ""
    )
    result = {
        "command": f"python benchmarks/tamer_diagnose.py {args.results} --task {args.task} --episodes {args.episodes} "
        f"--first-seed {args.first_seed} --out {args.out}" + fit_flags,
        "states": len(states),
        "expert_action_shares": (np.bincount(actions, minlength=17) / len(actions)).round(3).tolist(),
        "rows": rows,
        "fit_check": fit,
        "offline_check": offline,
    }
    write_result(args.out, result, ["rows"])


if __name__ == "__main__":
    main()
