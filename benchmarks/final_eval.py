"""
The final evaluation of finished cells whose models are on this machine (models are not committed): each cell's
final model, deterministic, on 100 episodes whose resets no periodic evaluation plays (``restart_seed(seed,
FINAL_EVALUATION_STEP)``), and for CAIR Env's and Teach's actors alone on the same resets
(:func:`sb3_cair.common.evaluation.final_evaluation`). Written to ``final_evaluation.json`` in the cell's folder
(committed with it); a cell that has one, from this script or from its training's ``--final-eval-episodes``, is
skipped. The success rate comes with its Wilson 95% interval: 100 episodes tell 0.3 from 0.5, a periodic
evaluation of 10 episodes does not.

    python benchmarks/final_eval.py benchmarks/results/env_learning              # every done cell below the folder
    python benchmarks/final_eval.py benchmarks/results/env_learning/rpmb/sac-small/seed_0 --episodes 200

The eval env is made from the run's own ``config.yml`` (its ``env_kwargs`` and ``env_wrapper``, as the zoo makes
its eval env), with the run's ``VecNormalize`` statistics where it kept them.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path
from typing import Any

from _common import code_version, cpu_name

REPO = Path(__file__).resolve().parents[1]
#: the file a cell's final evaluation is kept in (the same name the training writes beside its model)
FINAL = "final_evaluation.json"


def done_cells(folder: Path) -> list[Path]:
    """The done cells at or below ``folder`` (folders holding a ``cell.json`` whose status is done)."""
    markers = [folder / "cell.json"] if (folder / "cell.json").exists() else sorted(folder.glob("**/cell.json"))
    return [m.parent for m in markers if json.loads(m.read_text()).get("status") == "done"]


def recorded(cell: Path) -> Path | None:
    """The cell's final evaluation, if it has one: this script's (in the cell's folder) or its training's."""
    if (cell / FINAL).exists():
        return cell / FINAL
    found = sorted(cell.glob(f"logs/*/*/{FINAL}"))
    return found[-1] if found else None


def _entry(value: Any) -> dict[str, Any]:
    """A dict-valued entry of the run's records: the zoo keeps a hyperparameter entry's ``dict(...)`` string."""
    if isinstance(value, str):
        return dict(eval(value, {"dict": dict}))
    return dict(value or {})


def run_env_kwargs(model_path: Path) -> dict[str, Any]:
    """The ``--env-kwargs`` the run was started with (its ``args.yml``), as the zoo makes its envs with them."""
    import yaml

    found = sorted(model_path.parent.glob("*/args.yml"))
    if not found:
        return {}
    with open(found[0]) as f:
        args = dict(yaml.load(f, Loader=yaml.UnsafeLoader))  # the zoo writes an OrderedDict
    return _entry(args.get("env_kwargs"))


def make_vec_env(env_id: str, hyperparams: dict[str, Any], model_path: Path) -> Any:
    """The run's eval env as one VecEnv: its env kwargs and wrappers, a Monitor, its VecNormalize statistics."""
    import gymnasium as gym
    from rl_zoo3.utils import get_wrapper_class
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import sb3_cair.envs  # noqa: F401  (registers Robot Push Multi)

    wrapper = get_wrapper_class(hyperparams)
    kwargs = run_env_kwargs(model_path)

    def make() -> Any:
        env = Monitor(gym.make(env_id, **kwargs))
        return wrapper(env) if wrapper is not None else env

    venv = DummyVecEnv([make])
    stats = sorted(model_path.parent.glob("*/vecnormalize.pkl"))
    if stats:
        venv = VecNormalize.load(str(stats[0]), venv)
        venv.training, venv.norm_reward = False, False
    return venv


def shown(path: Path) -> str:
    """A path as the repository's root sees it (where it is inside the repository)."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def evaluate_cell(cell: Path, episodes: int) -> dict[str, Any]:
    import torch as th
    from diagnose import find_run
    from rl_zoo3.utils import ALGOS

    from sb3_cair.common.evaluation import final_evaluation_record
    from sb3_cair.zoo import register_cair

    th.set_num_threads(1)
    register_cair()
    record = json.loads((cell / "cell.json").read_text())
    model_path, env_id, hyperparams = find_run(cell)
    venv = make_vec_env(env_id, hyperparams, model_path)
    algo = record["row"]["algo"]
    small = {"buffer_size": 1, **({"teach_buffer_size": 1} if algo.startswith("cair") else {})}
    model = ALGOS[algo].load(model_path, env=venv, device="cpu", **small)
    keys = tuple(_entry(hyperparams.get("monitor_kwargs")).get("info_keywords", ()))
    found = final_evaluation_record(
        model, venv, episodes, int(record["seed"]), keys, model=str(model_path.relative_to(cell)),
        command=f"python benchmarks/final_eval.py {shown(cell)}" + (f" --episodes {episodes}" if episodes != 100 else ""),
        machine=f"{cpu_name()}, {platform.platform()}", code=code_version(),
    )  # fmt: skip
    venv.close()
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", type=Path, nargs="+", help="cell folders, or folders above them")
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    cells = [cell for folder in args.folders for cell in done_cells(folder)]
    if not cells:
        parser.error(f"no done cell (cell.json with status done) at or below {', '.join(map(str, args.folders))}")
    for cell in cells:
        if recorded(cell) is not None:
            print(f"has one: {cell}")
            continue
        if not list(cell.glob("logs/*/*/*.zip")):
            print(f"no model on this machine (models are not committed): {cell}")
            continue
        result = evaluate_cell(cell, args.episodes)
        (cell / FINAL).write_text(json.dumps(result, indent=1) + "\n")
        rates = {name: r.get("success_rate", r["mean_return"]) for name, r in result.items() if isinstance(r, dict)}
        print(f"{shown(cell)}: {rates}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
