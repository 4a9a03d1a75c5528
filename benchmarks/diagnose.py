"""
Diagnose a trained CAIR model with its teacher: what CAIR's blend, Teach's actor alone and Env's actor alone do,
each along its own trajectories from the same seeded resets (deterministic actions, as the evaluations act).

    python benchmarks/diagnose.py benchmarks/results/quick/rpm/cair-push/seed_0     # a cell of run.py
    python benchmarks/diagnose.py logs/cair/RobotPushMulti-v0_1                      # a zoo run folder
    python benchmarks/diagnose.py --model m.zip --env RobotPushMulti-v0 --teacher sb3_cair.teachers.PushTeacher

The teacher is re-created from the run's own ``config.yml`` (its ``env_wrapper``), so the approval measured is
the run's teacher's. Per actor: the task success at the episode's end (the headline), the return, the share of
steps the teacher approves (+1), and on Robot Push Multi the share of steps with gripper-ball contact and of
episodes that bring the ball to a goal at any time, that lose it off the table, and the mean steps it spends at a goal
(``steps_at_goal_mean``). Along the blend's trajectories: the trust per action
dimension (histogram), the share of dimensions at ``kappa``, and how far each learner's pre-squash mean sits
from zero (``|mu| > 2`` is deep in tanh's flat region, where actions near the bound barely differ), and both
learners' own estimates there (``learners``: each critic's mean value of its actor's deterministic action and the
entropy coefficients; a critic outside the range the rewards allow has diverged). Along Teach's own trajectories,
``teach_critic``: Teach's critic on its actor's action in the first ``CHECKED_STATES`` states of each episode,
against the discounted feedback that actor then earned from there (Teach's gamma), bounded by counting every step
after the episode's end as +1 (``earned_upper``, which also counts the most entropy SAC's soft value can add, from
Teach's entropy coefficient) or -1 (``earned_lower``); ``above_upper_frac`` is the share of states where the
critic rates its actor above anything it could earn (over-estimation, as at a collapse).
Writes ``diagnosis.json`` and ``diagnosis.png`` next to the model (or to ``--out``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from _common import load_cair_to_act, write_result

ACTORS = ("blend", "teach", "env")
#: the states of each episode where ``teach_critic`` sets Teach's critic against the feedback earned from them
CHECKED_STATES = 20
TRUST_BINS = np.linspace(0.0, 1.0, 21)
MEAN_BINS = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, np.inf])


def deterministic_actor(model: Any, which: str, normalize: Callable[[Any], Any] | None = None) -> Callable[[Any], np.ndarray]:
    """
    ``obs -> action`` (env units) of CAIR's blend, Teach's actor or Env's actor, deterministic.
    ``normalize`` maps the env's observation to the model's (a run trained with VecNormalize).
    """
    import torch as th

    if normalize is not None:
        raw = deterministic_actor(model, which)
        return lambda obs: raw(normalize(obs))
    if which not in ACTORS:
        raise ValueError(f"which must be one of {ACTORS}, got {which!r}.")
    policy = model.policy
    network = {"blend": None, "teach": model.teach_actor, "env": model.actor}[which]

    def act(obs: Any) -> np.ndarray:
        if network is None:
            return model.predict(obs, deterministic=True)[0]
        obs_tensor, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            action = network(obs_tensor, deterministic=True).cpu().numpy()
        return policy.unscale_action(action.reshape(-1, *model.action_space.shape))[0]

    return act


def learner_means(model: Any, obs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Env's and Teach's pre-squash means and the trust for one observation, each of shape (action_dim,)."""
    import torch as th

    obs_tensor, _ = model.policy.obs_to_tensor(obs)
    with th.no_grad():
        mean_env, _, _ = model.actor.get_action_dist_params(obs_tensor)
        mean_teach, _, _ = model.teach_actor.get_action_dist_params(obs_tensor)
        delta = model.policy.trust(obs_tensor)
    return mean_env.cpu().numpy()[0], mean_teach.cpu().numpy()[0], delta.cpu().numpy()[0]


def rollouts(
    act: Callable[[Any], np.ndarray],
    env: Any,
    episodes: int,
    seed: int,
    feedback_key: str = "feedback",
    model: Any = None,
    normalize: Callable[[Any], Any] | None = None,
    critic: tuple[Callable[[Any], float], float, float] | None = None,
) -> dict[str, Any]:
    """
    Run ``episodes`` episodes (resets seeded ``seed``, ``seed + 1``, ...) acting ``act(obs)``; what it did.
    With ``model`` (a CAIR), also the trust and both learners' pre-squash means in every state visited
    (``normalize``: the env's observation to the model's). With ``critic`` (``(value, gamma, bonus)``: ``value(obs)`` a
    critic's value of the acting actor's action, ``bonus`` as :func:`earned_bounds` takes it), ``teach_critic``: that
    value against the discounted feedback earned from each of the first ``CHECKED_STATES`` states of every episode
    (see the module docstring).
    """
    push_state = getattr(env.unwrapped, "push_state", None)
    steps = approved = spoken = contact = 0
    successes, reached, returns, lengths = [], [], [], []
    ball: dict[str, list[float]] = {"ball_off_table": [], "steps_at_goal": []}  # what the task's info says at the end
    deltas, means_env, means_teach, visited = [], [], [], []
    checked: list[tuple[float, float, float]] = []  # (critic's value, earned lower bound, upper bound) per state
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, total, ever_at_goal, info, started = False, 0.0, False, {}, steps
        critic_values, feedback = [], []
        while not done:
            if critic is not None and len(critic_values) < CHECKED_STATES:
                critic_values.append(critic[0](obs))
            if model is not None:
                visited.append(normalize(obs) if normalize else obs)
                mean_env, mean_teach, delta = learner_means(model, visited[-1])
                means_env.append(mean_env)
                means_teach.append(mean_teach)
                deltas.append(delta)
            obs, reward, terminated, truncated, info = env.step(act(obs))
            done = terminated or truncated
            total += float(reward)
            steps += 1
            value = info.get(feedback_key, 0)
            feedback.append(float(value))
            spoken += int(value != 0)
            approved += int(value > 0)
            if callable(push_state):
                state = push_state()
                contact += int(state.contact)
                ever_at_goal = ever_at_goal or state.goal_index is not None
        if critic is not None:
            checked += earned_bounds(critic_values, feedback, critic[1], bool(terminated), critic[2])
        successes.append(float(info.get("is_success", np.nan)))
        for key, values in ball.items():
            values.append(float(info.get(key, np.nan)))
        reached.append(float(ever_at_goal))
        returns.append(total)
        lengths.append(steps - started)
    result: dict[str, Any] = {
        "episodes": episodes,
        "steps": steps,
        "success_end": float(np.mean(successes)),
        "return_mean": float(np.mean(returns)),
        "returns": returns,
        "lengths": lengths,
        "approved_frac": approved / steps,
        "feedback_frac": spoken / steps,
    }
    if callable(push_state):
        result["contact_frac"] = contact / steps
        result["ever_at_goal_frac"] = float(np.mean(reached))
        result["ball_off_table_frac"] = float(np.mean(ball["ball_off_table"]))
        result["steps_at_goal_mean"] = float(np.mean(ball["steps_at_goal"]))
    if critic is not None and checked:
        q, lower, upper = np.array(checked).T
        result["teach_critic"] = {
            "gamma": critic[1],
            "entropy_bonus_per_step": critic[2],
            "states": len(checked),
            "q_mean": float(q.mean()),
            "earned_lower_mean": float(lower.mean()),
            "earned_upper_mean": float(upper.mean()),
            "above_upper_frac": float((q > upper).mean()),
            "below_lower_frac": float((q < lower).mean()),
        }
    if visited:
        from sb3_cair.common.evaluation import read_learners

        result["learners"] = read_learners(model, visited)
    if deltas:
        delta, mean_env, mean_teach = np.array(deltas), np.abs(means_env), np.abs(means_teach)
        result["trust"] = {
            "kappa": model.kappa,
            "mean_per_dim": delta.mean(axis=0).tolist(),
            "at_kappa_frac_per_dim": (delta >= model.kappa - 1e-6).mean(axis=0).tolist(),
            "histogram_per_dim": [np.histogram(delta[:, i], TRUST_BINS)[0].tolist() for i in range(delta.shape[1])],
            "bins": TRUST_BINS.tolist(),
        }
        result["pre_squash_abs_mean"] = {
            "env_mean": float(mean_env.mean()),
            "teach_mean": float(mean_teach.mean()),
            "env_beyond_2_frac": float((mean_env > 2).mean()),
            "teach_beyond_2_frac": float((mean_teach > 2).mean()),
            "env_histogram": np.histogram(mean_env, MEAN_BINS)[0].tolist(),
            "teach_histogram": np.histogram(mean_teach, MEAN_BINS)[0].tolist(),
            "bins": [float(b) for b in MEAN_BINS[:-1]] + ["inf"],
        }
    return result


def earned_bounds(
    values: list[float], feedback: list[float], gamma: float, terminated: bool, bonus: float = 0.0
) -> list[tuple[float, float, float]]:
    """For each state ``t`` with a critic's value ``values[t]``: that value, and the discounted feedback earned from
    ``t`` to the episode's end with every step after it counted as -1 and as +1 (none after a termination).
    ``bonus``: the most a soft critic's entropy term can add per step (``entropy_bonus``), from the step after ``t``
    on, added to the upper bound; the term has no lower limit (a saturated policy), so the lower bound is the
    feedback's alone."""
    rows = []
    for t, value in enumerate(values):
        rest = feedback[t:]
        discounts = gamma ** np.arange(len(rest))
        earned = float(np.sum(np.array(rest) * discounts))
        tail = 0.0 if terminated else gamma ** len(rest) / (1.0 - gamma) if gamma < 1.0 else float("inf")
        entropy = bonus * (float(np.sum(discounts[1:])) + tail) if bonus else 0.0
        rows.append((value, earned - tail, earned + tail + entropy))
    return rows


def entropy_bonus(model: Any) -> float:
    """The most Teach's soft critic counts for its actor's entropy in one step: its entropy coefficient times the
    largest entropy a tanh-squashed action can have, that of the uniform law on ``[-1, 1]^d`` (``d log 2``)."""
    from sb3_cair.common.evaluation import entropy_coefficient_value

    alpha = entropy_coefficient_value(model, ("teach_log_ent_coef", "teach_ent_coef_tensor"))
    return float(alpha or 0.0) * int(np.prod(model.action_space.shape)) * float(np.log(2.0))


def teach_critic_value(model: Any, normalize: Callable[[Any], Any] | None = None) -> Callable[[Any], float]:
    """``obs -> `` Teach's lower twin critic's value of its actor's deterministic action there."""
    from sb3_cair.common.evaluation import deterministic_q

    def value(obs: Any) -> float:
        obs_tensor, _ = model.policy.obs_to_tensor(normalize(obs) if normalize else obs)
        return deterministic_q(model.teach_actor, model.teach_critic, obs_tensor)

    return value


def diagnose(
    model: Any, env: Any, episodes: int = 20, seed: int = 1000, normalize: Callable[[Any], Any] | None = None
) -> dict[str, Any]:
    """Every actor's :func:`rollouts` from the same seeded resets (``normalize``: as in :func:`rollouts`), with
    ``teach_critic`` on Teach's."""
    key = model.feedback_key
    return {
        which: rollouts(
            deterministic_actor(model, which, normalize),
            env,
            episodes,
            seed,
            key,
            model if which == "blend" else None,
            normalize,
            (teach_critic_value(model, normalize), float(model.teach_gamma), entropy_bonus(model))
            if which == "teach"
            else None,
        )
        for which in ACTORS
    }


def plot(result: dict[str, Any], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    shares = ("success_end", "ever_at_goal_frac", "ball_off_table_frac", "approved_frac", "contact_frac")
    metrics = [m for m in shares if m in result["blend"]]
    width = 0.8 / len(ACTORS)
    for k, which in enumerate(ACTORS):
        axes[0].bar(np.arange(len(metrics)) + k * width, [result[which][m] for m in metrics], width, label=which)
    axes[0].set_xticks(np.arange(len(metrics)) + width, metrics, fontsize=8)
    axes[0].set_ylim(0, 1)
    axes[0].set_title("each actor along its own trajectories")
    axes[0].legend()
    trust = result["blend"]["trust"]
    centres = (np.array(trust["bins"][:-1]) + np.array(trust["bins"][1:])) / 2
    for i, counts in enumerate(trust["histogram_per_dim"]):
        axes[1].step(centres, np.array(counts) / max(sum(counts), 1), where="mid", label=f"dim {i}")
    axes[1].axvline(trust["kappa"], color="grey", ls=":", label="kappa")
    axes[1].set_xlabel("trust delta")
    axes[1].set_ylabel("share of steps")
    axes[1].set_title("trust per action dimension (blend's trajectories)")
    axes[1].legend(fontsize=7)
    means = result["blend"]["pre_squash_abs_mean"]
    labels = [f">{b}" if b == means["bins"][-2] else str(b) for b in means["bins"][:-1]]
    for k, who in enumerate(("env", "teach")):
        counts = np.array(means[f"{who}_histogram"], dtype=float)
        axes[2].bar(np.arange(len(counts)) + k * 0.4, counts / max(counts.sum(), 1), 0.4, label=who)
    axes[2].set_xticks(np.arange(len(labels)) + 0.2, labels)
    axes[2].set_xlabel("|pre-squash mean| (bin start)")
    axes[2].set_title("how far each learner's mean sits from zero")
    axes[2].legend()
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def load_normalizer(model_path: Path) -> Callable[[Any], Any] | None:
    """The observation normalization a zoo run saved next to its model (``<env>/vecnormalize.pkl``), if any."""
    import pickle

    found = sorted(Path(model_path).parent.glob("*/vecnormalize.pkl"))
    if not found:
        return None
    with open(found[0], "rb") as f:  # written by the zoo run itself
        normalizer = pickle.load(f)
    return normalizer.normalize_obs


def find_run(folder: Path) -> tuple[Path, str, dict[str, Any]]:
    """(final model, env id, hyperparameters) of a run.py cell or a zoo run folder."""
    import yaml

    configs = sorted(folder.glob("**/config.yml"))
    if not configs:
        raise SystemExit(f"{folder} has no config.yml below it: give a cell folder of run.py or a zoo run folder.")
    config = configs[-1]
    env_id = config.parent.name
    models = sorted(config.parent.parent.glob(f"{env_id}.zip")) or sorted(config.parent.parent.glob("best_model.zip"))
    if not models:
        raise SystemExit(
            f"{config.parent.parent} has no {env_id}.zip (models are not committed): run the cell or training again "
            "on this machine, or pass --model."
        )
    with open(config) as f:
        hyperparams = dict(yaml.load(f, Loader=yaml.UnsafeLoader))  # the zoo writes an OrderedDict
    return models[0], env_id, hyperparams


def make_env(env_id: str, hyperparams: dict[str, Any]) -> Any:
    import gymnasium as gym
    from rl_zoo3.utils import get_wrapper_class

    import sb3_cair.envs  # noqa: F401  (registers Robot Push Multi)

    wrapper = get_wrapper_class(hyperparams)
    env = gym.make(env_id)
    return wrapper(env) if wrapper is not None else env


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, nargs="?", help="a cell folder of run.py or a zoo run folder")
    parser.add_argument("--model", type=Path, help="a saved CAIR model (instead of a run folder)")
    parser.add_argument("--env", help="with --model: the env id")
    parser.add_argument("--teacher", nargs="+", default=[], help="with --model: teacher wrapper(s), dotted paths")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first reset (then +1 per episode)")
    parser.add_argument("--out", type=Path, help="output folder (default: the model's folder)")
    args = parser.parse_args(argv)
    if (args.run is None) == (args.model is None):
        parser.error("give a run folder, or --model with --env and --teacher")
    if args.model is not None:
        if not args.env or not args.teacher:
            parser.error("--model needs --env and --teacher")
        model_path, env_id, hyperparams = args.model, args.env, {"env_wrapper": args.teacher}
    else:
        model_path, env_id, hyperparams = find_run(args.run)

    import torch as th

    th.set_num_threads(1)
    env = make_env(env_id, hyperparams)
    model = load_cair_to_act(model_path, env)
    normalize = load_normalizer(model_path)
    result = diagnose(model, env, args.episodes, args.seed, normalize)
    env.close()
    out = args.out or Path(model_path).parent
    out.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/diagnose.py " + (
        str(args.run) if args.run else f"--model {args.model} --env {args.env} --teacher {' '.join(args.teacher)}"
    )
    command += f" --episodes {args.episodes} --seed {args.seed}"
    summary = {which: {k: v for k, v in r.items() if k not in ("trust", "pre_squash_abs_mean")} for which, r in result.items()}
    record = {
        "command": command,
        "model": str(model_path),
        "env_id": env_id,
        "teacher": hyperparams.get("env_wrapper"),
        "observations_normalized": normalize is not None,
        "summary": summary,
        **result,
    }
    write_result(str(out / "diagnosis.json"), record, ["summary"])
    plot(result, out / "diagnosis.png", f"{model_path} on {env_id}, teacher {hyperparams.get('env_wrapper')}")
    print(f"wrote {out / 'diagnosis.json'} and {out / 'diagnosis.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
