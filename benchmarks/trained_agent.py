"""
What the shipped trained agent scores: its deterministic policy over seeded episodes (reset seeds 0, 1, ...).

    python benchmarks/trained_agent.py --algo cair --env BipedalWalker-v3 --episodes 10

Loads ``trained/<algo>/<env>_1/<env>.zip`` as ``python -m sb3_cair.enjoy -f trained/`` does (the env made bare: the
teacher wrapper of its config only writes feedback, which acting does not read), and writes
``benchmarks/results/trained_<algo>_<env>.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import code_version, write_result
from diagnose import rollouts

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="cair")
    parser.add_argument("--env", default="BipedalWalker-v3")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--folder", type=Path, default=ROOT / "trained")
    args = parser.parse_args(argv)
    import gymnasium as gym
    import torch

    import sb3_cair  # noqa: F401  (registers the tasks)
    from sb3_cair.zoo import ALGORITHMS

    torch.set_num_threads(1)
    path = args.folder / args.algo / f"{args.env}_1" / f"{args.env}.zip"
    model = ALGORITHMS[args.algo].load(path, device="cpu", buffer_size=1)
    env = gym.make(args.env)
    done = rollouts(lambda obs: model.predict(obs, deterministic=True)[0], env, args.episodes, seed=0)
    returns, lengths = done["returns"], done["lengths"]
    result = {
        "command": f"python benchmarks/trained_agent.py --algo {args.algo} --env {args.env} --episodes {args.episodes}",
        "code": code_version(),
        "model": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
        "model_bytes": path.stat().st_size,
        "reset_seeds": list(range(args.episodes)),
        "returns": [round(r, 1) for r in returns],
        "episode_lengths": lengths,
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "min_return": float(np.min(returns)),
        "episodes_above_100": int(sum(r > 100 for r in returns)),
    }
    write_result(str(ROOT / "benchmarks" / "results" / f"trained_{args.algo}_{args.env}.json"), result,
                 ["returns", "mean_return", "episodes_above_100"])  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
