"""
An ``EvalCallback`` that also records what each evaluation episode's last ``info`` says, beside SB3's success.

SB3's :class:`~stable_baselines3.common.callbacks.EvalCallback` keeps ``info["is_success"]`` of each evaluation
episode (``successes`` in ``evaluations.npz``). :class:`InfoEvalCallback` keeps any further keys the same way: on
Robot Push Multi, what happened to the ball (``ever_at_goal``, ``steps_at_goal``, ``ball_off_table``; see
:mod:`sb3_cair.envs.robot_push_multi`). Each key becomes an array of shape (evaluations, episodes) in
``evaluations.npz`` under its own name, and its mean is logged as ``eval/<key>``. For a policy that blends two
learners (CAIR's: it keeps the trust of its last action in ``last_trust``), each episode's mean trust is kept the
same way as ``trust_mean``, logged as ``eval/trust_mean``: how much the evaluated policy followed its teacher's
learner, evaluation by evaluation.

For an actor-critic (SAC, TD3, CAIR) each evaluation also reads the learners' own estimates, one number per
evaluation (an array of shape (evaluations,)): ``q_mean``, the mean over the states the evaluation visited of the
critic's value of its actor's deterministic action (the lower of twin critics, as SB3's targets take it), and
``ent_coef``, SAC's entropy coefficient; for CAIR ``teach_q_mean`` and ``teach_ent_coef`` are Teach's. A critic
whose values leave the range the task's rewards allow (on Robot Push Multi, -1 a step: between -1/(1 - gamma) and
0) has diverged, whatever the success says. Reading them takes no random numbers: training is unchanged.

For a policy made of two learners (CAIR's, whose policy has ``acting_as``), each evaluation also evaluates each
learner's actor alone, deterministic as the blend's evaluation is, on the same reset seeds: ``env_results`` and
``env_successes`` (Env's actor), ``teach_results`` and ``teach_successes`` (Teach's), of shape (evaluations,
episodes) as SB3's ``results`` and ``successes``, logged as ``eval/env_mean_reward``, ``eval/env_success_rate`` and
the same for ``teach``. Where no ``eval_seed`` is given, those three evaluations are seeded from the model's seed
and the step count, so that they play the same episodes.

    >>> from sb3_cair.common.evaluation import InfoEvalCallback
    >>> callback = InfoEvalCallback(eval_env, info_keys=("ever_at_goal", "ball_off_table"), log_path="logs/")  # doctest: +SKIP

``sb3_cair.train`` uses it in place of the zoo's ``EvalCallback``, with the keys of the entry's
``monitor_kwargs: dict(info_keywords=(...))``. A run resumed from a checkpoint keeps the evaluations it had made
by then (:meth:`InfoEvalCallback.resume`).
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_cair.common.checkpoints import fresh_physics, restart_seed

#: Arrays of ``evaluations.npz`` that SB3's EvalCallback writes; further info keys may not take these names.
SB3_EVALUATION_ARRAYS = ("timesteps", "results", "ep_lengths", "successes")
#: The array of each evaluation episode's mean trust, for a policy that blends two learners.
TRUST_KEY = "trust_mean"
#: The arrays of the learners' own estimates, one value per evaluation: (key, actor, critic, entropy coefficient),
#: read where the model has them (see the module docstring).
LEARNER_READINGS = (
    ("q_mean", "actor", "critic", None),
    ("ent_coef", None, None, ("log_ent_coef", "ent_coef_tensor")),
    ("teach_q_mean", "teach_actor", "teach_critic", None),
    ("teach_ent_coef", None, None, ("teach_log_ent_coef", "teach_ent_coef_tensor")),
)
LEARNER_KEYS = tuple(reading[0] for reading in LEARNER_READINGS)
#: The learners evaluated alone beside a two-learner policy's blend, and the arrays each one's evaluation fills.
ALONE = ("env", "teach")
ALONE_KEYS = tuple(f"{learner}_{array}" for learner in ALONE for array in ("results", "successes"))


def deterministic_q(actor: Any, critic: Any, observations: Any) -> float:
    """Mean over ``observations`` (a batch, as the policy takes it) of the lower twin critic's value of the actor's
    deterministic action; no gradients and no random numbers."""
    with th.no_grad():
        actions = actor(observations, deterministic=True) if hasattr(actor, "action_dist") else actor(observations)
        return float(th.cat(critic(observations, actions), dim=1).min(dim=1).values.mean())


def entropy_coefficient_value(model: Any, names: tuple[str, str]) -> float | None:
    """A SAC-type learner's entropy coefficient (learned: ``exp(log_ent_coef)``; fixed: the tensor), or None."""
    log_value, fixed = (getattr(model, name, None) for name in names)
    if log_value is not None:
        return float(th.exp(log_value.detach()).mean())
    return float(fixed) if fixed is not None else None


def read_learners(model: Any, visited: list[Any]) -> dict[str, float]:
    """Each of ``LEARNER_READINGS`` that ``model`` has, on the states ``visited`` (observations as the policy takes
    them, one per step; NaN for a critic's reading when there are none)."""
    values: dict[str, float] = {}
    batch = None
    if visited:
        first = visited[0]
        stacked = {k: np.stack([o[k] for o in visited]) for k in first} if isinstance(first, dict) else np.stack(visited)
        batch, _ = model.policy.obs_to_tensor(stacked)
    for key, actor, critic, ent_coef in LEARNER_READINGS:
        if ent_coef is not None:
            value = entropy_coefficient_value(model, ent_coef)
            if value is not None:
                values[key] = value
        elif getattr(model, actor, None) is not None and getattr(model, critic, None) is not None:  # type: ignore[arg-type]
            networks = getattr(model, actor), getattr(model, critic)  # type: ignore[arg-type]
            values[key] = deterministic_q(*networks, batch) if batch is not None else float("nan")
    return values


class InfoEvalCallback(EvalCallback):
    """
    :class:`~stable_baselines3.common.callbacks.EvalCallback` that records ``info_keys`` of each evaluation
    episode's last step (see the module docstring).

    :param eval_env: the evaluation environment
    :param info_keys: the ``info`` keys to record (each a number at the episode's last step); ``is_success`` is
        SB3's own and needs no listing
    :param eval_seed: if given, each evaluation's episodes are seeded from it and the step count (the same
        episodes whatever evaluations came before, as a resumed run needs); ``None``: the eval env goes on
    :param kwargs: the keyword arguments of ``EvalCallback``
    """

    def __init__(self, eval_env: Any, info_keys: Sequence[str] = (), eval_seed: int | None = None, **kwargs: Any):
        super().__init__(eval_env, **kwargs)
        self.eval_seed = eval_seed
        info_keys = tuple(info_keys)
        reserved = (*SB3_EVALUATION_ARRAYS, TRUST_KEY, *LEARNER_KEYS, *ALONE_KEYS)
        taken = [key for key in info_keys if key in reserved and key != "successes"]
        if taken or not all(isinstance(key, str) and key for key in info_keys):
            raise ValueError(
                f"info_keys must be info key names other than {SB3_EVALUATION_ARRAYS[:3]} (SB3's own arrays), "
                f"got {info_keys!r}."
            )
        self.info_keys = tuple(key for key in dict.fromkeys(info_keys) if key not in ("is_success", "successes"))
        self.evaluations_info: dict[str, list[list[float]]] = {key: [] for key in self.info_keys}
        self._info_buffer: dict[str, list[float]] = {key: [] for key in self.info_keys}
        self.evaluations_trust: list[list[float]] = []  # per evaluation, each episode's mean trust (blending policies)
        self._trust_buffer: list[float] = []
        self._trust_running: dict[int, list[float]] = {}  # per eval env, the trust of each step of its episode
        self.evaluations_learners: dict[str, list[float]] = {}  # per reading the model has, one value per evaluation
        self._visited: list[Any] = []  # the states this evaluation acted in, for the critics' readings
        self._episodes_done = 0  # ... and how many of its episodes have ended
        self._readings_now: dict[str, float] = {}  # its readings, once its last episode has ended
        self.evaluations_alone: dict[str, list[list[float]]] = {}  # ALONE_KEYS, for a policy of two learners

    def _init_callback(self) -> None:
        super()._init_callback()
        # Evaluate on the step count's schedule, as a run that went through does: SB3 counts calls from the start of
        # this learn() call, so a run resumed from a checkpoint taken between two rollouts (at 50,048 steps with
        # train_freq 64, or 10,002 with 6 envs) would evaluate at 55,048, ... and miss the last evaluation.
        self.n_calls = self.model.num_timesteps // self.model.n_envs

    def _blends(self) -> bool:
        return self.model is not None and hasattr(self.model.policy, "last_trust")

    def _two_learners(self) -> bool:
        return self.model is not None and hasattr(self.model.policy, "acting_as")

    def _evaluation_seed(self) -> int | None:
        """The seed of this evaluation's episodes: ``eval_seed``'s, else for two learners the model's, else None."""
        if self.eval_seed is not None:
            return restart_seed(self.eval_seed, self.num_timesteps)
        if self._two_learners():
            return restart_seed(self.model.seed, self.num_timesteps)
        return None

    def _seed_episodes(self, seed: int | None) -> None:
        """Seed the next evaluation's episodes (None: the eval env goes on), on a new physics world where the env
        keeps one (see ``fresh_physics``)."""
        if seed is not None:
            fresh_physics(self.eval_env)
            self.eval_env.seed(seed)

    def _evaluate_alone(self, learner: str, seed: int | None) -> None:
        """Evaluate one learner's actor alone on the episodes the blend's evaluation played (``seed``)."""
        self._seed_episodes(seed)
        successes: list[float] = []

        def success(locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
            if locals_["done"] and "is_success" in locals_["info"]:
                successes.append(float(locals_["info"]["is_success"]))

        with self.model.policy.acting_as(learner):  # type: ignore[operator]
            returns, _ = evaluate_policy(
                self.model, self.eval_env, n_eval_episodes=self.n_eval_episodes, render=self.render,
                deterministic=self.deterministic, return_episode_rewards=True, warn=self.warn, callback=success,
            )  # fmt: skip
        results = [float(r) for r in returns]  # type: ignore[union-attr]
        for array, values in (("results", results), ("successes", successes)):
            if array == "successes" and not successes:
                continue
            self._keep(self.evaluations_alone.setdefault(f"{learner}_{array}", []), values)
        self.logger.record(f"eval/{learner}_mean_reward", float(np.mean(results)))
        if successes:
            self.logger.record(f"eval/{learner}_success_rate", float(np.mean(successes)))

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        observations, i = locals_.get("observations"), int(locals_["i"])
        if observations is not None:  # the state the step acted in (as the policy was given it)
            self._visited.append(
                {k: v[i] for k, v in observations.items()} if isinstance(observations, dict) else observations[i]
            )
        if locals_["done"]:
            self._episodes_done += 1
            if self._episodes_done == self.n_eval_episodes:  # logged before EvalCallback dumps the evaluation's line
                self._readings_now = read_learners(self.model, self._visited)
                for key, value in self._readings_now.items():
                    self.logger.record(f"eval/{key}", value)
        trust = getattr(self.model.policy, "last_trust", None)
        if trust is not None:  # the trust of the action this step took, in this eval env
            self._trust_running.setdefault(int(locals_["i"]), []).append(float(trust[int(locals_["i"])].mean()))
        if not locals_["done"]:
            return
        if self._blends():
            self._trust_buffer.append(float(np.mean(self._trust_running.pop(int(locals_["i"]), [np.nan]))))
            if len(self._trust_buffer) == self.n_eval_episodes:  # logged before EvalCallback dumps the evaluation's line
                self.logger.record(f"eval/{TRUST_KEY}", float(np.mean(self._trust_buffer)))
        info = locals_["info"]
        for key in self.info_keys:
            if key not in info:
                raise KeyError(
                    f"The evaluation env's last info has no {key!r} (it has {sorted(info)}): record only keys the "
                    "env writes (monitor_kwargs' info_keywords of the hyperparameter entry)."
                )
            self._info_buffer[key].append(float(info[key]))
        if len(self._info_buffer[self.info_keys[0]] if self.info_keys else ()) == self.n_eval_episodes:
            for key in self.info_keys:  # logged before EvalCallback dumps the evaluation's line
                self.logger.record(f"eval/{key}", float(np.mean(self._info_buffer[key])))

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self._info_buffer = {key: [] for key in self.info_keys}
            self._trust_buffer, self._trust_running, self._visited = [], {}, []
            self._episodes_done, self._readings_now = 0, {}
            seed = self._evaluation_seed()
            self._seed_episodes(seed)
        continue_training = super()._on_step()
        if evaluating and self._two_learners():
            for learner in ALONE:
                self._evaluate_alone(learner, seed)
        if evaluating:
            for key, value in self._readings_now.items():
                self._keep(self.evaluations_learners.setdefault(key, []), value)
        if evaluating and self._blends():
            self._keep(self.evaluations_trust, self._trust_buffer)
        if (
            evaluating
            and self.log_path is not None
            and (self.info_keys or self._blends() or self.evaluations_learners or self.evaluations_alone)
        ):
            for key in self.info_keys:
                self.evaluations_info[key].append(self._info_buffer[key])
            self._save()
        return continue_training

    def _keep(self, kept: list[Any], value: Any) -> None:
        """Append this evaluation's ``value`` to ``kept``, first filling the evaluations made before it was kept (a run
        resumed from a file written before the array existed) with NaN: one per evaluation, or one per episode for an
        array of episodes."""
        missing = max(len(self.evaluations_timesteps) - 1 - len(kept), 0)
        if isinstance(value, list):
            kept += [[float("nan")] * self.n_eval_episodes for _ in range(missing)]
        else:
            kept += [float("nan")] * missing
        kept.append(value)

    def _save(self) -> None:
        assert self.log_path is not None
        arrays: dict[str, Any] = {
            "timesteps": self.evaluations_timesteps,
            "results": self.evaluations_results,
            "ep_lengths": self.evaluations_length,
            **({"successes": self.evaluations_successes} if self.evaluations_successes else {}),
            **self.evaluations_info,
            **({TRUST_KEY: self.evaluations_trust} if self.evaluations_trust else {}),
            **self.evaluations_learners,
            **self.evaluations_alone,
        }
        np.savez(self.log_path, **arrays)

    def resume(self, evaluations: str | Path, up_to_timesteps: int) -> int:
        """
        Start from the evaluations an earlier run of the same experiment made at or before ``up_to_timesteps``
        (the checkpoint it resumes from), so that ``evaluations.npz`` holds the whole run. Returns how many were kept.

        :param evaluations: the earlier run's ``evaluations.npz``
        :param up_to_timesteps: keep the evaluations made at this step count or before
        """
        with np.load(evaluations) as data:
            if "timesteps" not in data or "results" not in data:
                raise ValueError(f"{evaluations} is not an evaluations.npz of EvalCallback (no timesteps/results).")
            keep = np.asarray(data["timesteps"]) <= up_to_timesteps
            n = int(keep.sum())
            self.evaluations_timesteps = [int(t) for t in np.asarray(data["timesteps"])[:n]]
            self.evaluations_results = [list(r) for r in np.asarray(data["results"])[:n]]
            self.evaluations_length = [list(r) for r in np.asarray(data["ep_lengths"])[:n]]
            if "successes" in data:
                self.evaluations_successes = [list(r) for r in np.asarray(data["successes"])[:n]]
            for key in self.info_keys:  # a key the earlier run did not record is NaN there
                earlier = np.asarray(data[key])[:n] if key in data else np.full((n, self.n_eval_episodes), np.nan)
                self.evaluations_info[key] = [list(r) for r in earlier]
            if TRUST_KEY in data:  # (a blending policy's; rows it lacks are filled in at the next evaluation)
                self.evaluations_trust = [list(r) for r in np.asarray(data[TRUST_KEY])[:n]]
            for key in LEARNER_KEYS:  # (the same)
                if key in data:
                    self.evaluations_learners[key] = [float(v) for v in np.asarray(data[key])[:n]]
            for key in ALONE_KEYS:  # (the same)
                if key in data:
                    self.evaluations_alone[key] = [list(r) for r in np.asarray(data[key])[:n]]
        if self.evaluations_results:
            self.best_mean_reward = max(float(np.mean(r)) for r in self.evaluations_results)
            self.last_mean_reward = float(np.mean(self.evaluations_results[-1]))
        return n


#: The step count whose restart seed seeds a run's final evaluation (``restart_seed(seed, FINAL_EVALUATION_STEP)``):
#: far beyond any budget, so no periodic evaluation plays its episodes.
FINAL_EVALUATION_STEP = 1_000_000_000


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a proportion, ``successes`` of ``n`` (95% with the default ``z``)."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * float(np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))) / (1 + z * z / n)
    return (centre - half, centre + half)


def final_evaluation(
    model: Any, eval_env: Any, n_episodes: int = 100, seed: int | None = None, info_keys: Sequence[str] = ()
) -> dict[str, dict[str, Any]]:
    """
    The final evaluation of a trained model: ``n_episodes`` deterministic episodes on ``eval_env`` (a VecEnv) from
    resets seeded with ``restart_seed(seed, FINAL_EVALUATION_STEP)`` (``seed``: the model's where not given), which
    no periodic evaluation of :class:`InfoEvalCallback` plays. For a policy of two learners (CAIR's), each learner's
    actor alone is evaluated too, on the same resets.

    Returns, per policy (``"policy"``: the model as it acts; ``"env"`` and ``"teach"``: each learner alone), the
    episodes, their mean return and, where the env reports ``is_success``, the successes, the success rate and its
    Wilson 95% interval (:func:`wilson_interval`, to 4 digits), and the mean of each of ``info_keys`` at the
    episodes' last step.

        >>> final = final_evaluation(model, eval_env, n_episodes=100)  # doctest: +SKIP
        >>> final["policy"]["success_rate"], final["policy"]["wilson_95"]  # doctest: +SKIP
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}.")
    reset_seed = restart_seed(model.seed if seed is None else seed, FINAL_EVALUATION_STEP)
    learners = ("policy", *ALONE) if hasattr(model.policy, "acting_as") else ("policy",)
    found: dict[str, dict[str, Any]] = {}
    for learner in learners:
        last_infos: list[dict[str, Any]] = []

        def keep(locals_: dict[str, Any], globals_: dict[str, Any], kept: list[dict[str, Any]] = last_infos) -> None:
            if locals_["done"]:
                kept.append(locals_["info"])

        fresh_physics(eval_env)
        eval_env.seed(reset_seed)
        with model.policy.acting_as(learner) if learner != "policy" else nullcontext():
            returns, _ = evaluate_policy(
                model, eval_env, n_eval_episodes=n_episodes, deterministic=True, return_episode_rewards=True,
                callback=keep, warn=False,
            )  # fmt: skip
        result: dict[str, Any] = {"episodes": len(returns), "mean_return": float(np.mean(returns))}  # type: ignore[arg-type]
        if last_infos and all("is_success" in info for info in last_infos):
            hits = int(sum(float(info["is_success"]) for info in last_infos))
            low, high = wilson_interval(hits, len(last_infos))
            result.update(successes=hits, success_rate=hits / len(last_infos), wilson_95=[round(low, 4), round(high, 4)])
        for key in info_keys:
            if key != "is_success" and all(key in info for info in last_infos):
                result[key] = float(np.mean([float(info[key]) for info in last_infos]))
        found[learner] = result
    return found


def final_evaluation_record(
    model: Any, eval_env: Any, n_episodes: int, seed: int, info_keys: Sequence[str] = (), /, **about: Any
) -> dict[str, Any]:
    """:func:`final_evaluation` as ``final_evaluation.json`` keeps it: the episodes, which resets, the model's step
    count, then ``about`` (what made it, where), then each policy's results."""
    found = final_evaluation(model, eval_env, n_episodes, seed=seed, info_keys=info_keys)
    return {
        "episodes": n_episodes,
        "resets": f"restart_seed({seed}, {FINAL_EVALUATION_STEP})",
        "num_timesteps": int(model.num_timesteps),
        "deterministic": True,
        **about,
        **found,
    }
