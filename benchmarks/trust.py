"""
How much the trained CAIR models of a results folder trust their teacher: for every finished CAIR cell written
by ``benchmarks/run.py``, load its final model, act deterministically (as the evaluations do) for ``--steps``
env steps from seeded resets, and measure the per-dimension trust ``delta = min(tanh(KL), kappa)`` at every
state visited.

    python benchmarks/trust.py benchmarks/results/quick          # writes trust.json there

Reports, per cell and per row (mean over seeds): the mean trust, the fraction of action dimensions at the cap
``kappa``, the fraction below 0.1 (acting essentially from Env), the mean distance between the two learners'
(pre-squash) means, and Env's mean std (the scale the KL measures that distance in). The teacher wrapper is
not needed to act, so the bare task env is used.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from _common import load_cair_to_act, write_result


def cair_cells(results: Path) -> list[tuple[dict, Path]]:
    """(cell record, final model path) for every finished CAIR cell of a profile folder."""
    cells = []
    for marker in sorted(results.glob("*/*/seed_*/cell.json")):
        record = json.loads(marker.read_text())
        if record.get("status") != "done" or record["row"]["algo"] != "cair":
            continue
        env_id = record["row"]["env_id"]
        models = sorted(marker.parent.glob(f"logs/cair/{env_id}_*/{env_id}.zip"))
        if not models:
            raise FileNotFoundError(
                f"{marker.parent} is marked done but has no final model ({env_id}.zip); models are not committed, "
                "so measure trust on the machine that ran the cells, or rerun them with benchmarks/run.py."
            )
        cells.append((record, models[-1]))
    return cells


def measure(model_path: Path, env_id: str, steps: int, seed: int) -> dict[str, float]:
    import gymnasium as gym
    import torch as th

    import sb3_cair.envs  # noqa: F401  (registers Robot Push Multi)

    env = gym.make(env_id)
    model = load_cair_to_act(model_path, env)
    obs, _ = env.reset(seed=seed)
    deltas, gaps, stds, episodes = [], [], [], 1
    for _ in range(steps):
        obs_t, _ = model.policy.obs_to_tensor(obs)
        with th.no_grad():
            mean_env, log_std, kwargs = model.actor.get_action_dist_params(obs_t)
            std_env = model.actor.action_dist.proba_distribution(mean_env, log_std, **kwargs).distribution.stddev
            mean_teach, _, _ = model.teach_actor.get_action_dist_params(obs_t)
        gaps.append(float((mean_teach - mean_env).abs().mean()))
        stds.append(float(std_env.mean()))
        action, _ = model.predict(obs, deterministic=True)
        deltas.append(model.policy.last_trust.cpu().numpy().ravel())  # the trust of the action just chosen
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset(seed=seed + episodes)
            episodes += 1
    env.close()
    delta = np.concatenate(deltas)
    kappa = model.kappa
    return {
        "kappa": kappa,
        "trust_mean": float(delta.mean()),
        "at_cap_frac": float(np.mean(delta >= kappa - 1e-6)),
        "below_0.1_frac": float(np.mean(delta < 0.1)),
        "mean_gap": float(np.mean(gaps)),
        "mean_env_std": float(np.mean(stds)),
        "steps": steps,
        "episodes_started": episodes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path, help="a profile folder, e.g. benchmarks/results/quick")
    parser.add_argument("--steps", type=int, default=1000, help="env steps acted per model (default 1000)")
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first reset (then +1 per episode)")
    parser.add_argument("--out", type=Path, default=None, help="JSON output (default <results>/trust.json)")
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        parser.error(f"{args.results} is not a folder; pass a profile folder written by benchmarks/run.py.")

    import torch as th

    th.set_num_threads(1)
    cells = cair_cells(args.results)
    if not cells:
        parser.error(f"{args.results} has no finished CAIR cell; run benchmarks/run.py first.")
    per_cell, by_row = [], {}
    for record, model_path in cells:
        row = f"{record['row']['task']}/{record['row']['name']}"
        result = {"row": row, "seed": record["seed"], **measure(model_path, record["row"]["env_id"], args.steps, args.seed)}
        per_cell.append(result)
        by_row.setdefault(row, []).append(result)
        print(f"{row} seed {record['seed']}: trust {result['trust_mean']:.3f}, at kappa {result['at_cap_frac']:.0%}, "
              f"below 0.1 {result['below_0.1_frac']:.0%}, |mu_teach - mu_env| {result['mean_gap']:.3f}, "
              f"Env std {result['mean_env_std']:.3f}")  # fmt: skip
    keys = ("trust_mean", "at_cap_frac", "below_0.1_frac", "mean_gap", "mean_env_std")
    rows = {
        row: {"seeds": [r["seed"] for r in results], **{k: float(np.mean([r[k] for r in results])) for k in keys}}
        for row, results in by_row.items()
    }
    command = f"python benchmarks/trust.py {args.results} --steps {args.steps} --seed {args.seed}"
    write_result(str(args.out or args.results / "trust.json"), {"command": command, "rows": rows, "cells": per_cell}, ["rows"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
