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

    >>> from sb3_cair.common.evaluation import InfoEvalCallback
    >>> callback = InfoEvalCallback(eval_env, info_keys=("ever_at_goal", "ball_off_table"), log_path="logs/")  # doctest: +SKIP

``sb3_cair.train`` uses it in place of the zoo's ``EvalCallback``, with the keys of the entry's
``monitor_kwargs: dict(info_keywords=(...))``. A run resumed from a checkpoint keeps the evaluations it had made
by then (:meth:`InfoEvalCallback.resume`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback

from sb3_cair.common.checkpoints import restart_seed

#: Arrays of ``evaluations.npz`` that SB3's EvalCallback writes; further info keys may not take these names.
SB3_EVALUATION_ARRAYS = ("timesteps", "results", "ep_lengths", "successes")
#: The array of each evaluation episode's mean trust, for a policy that blends two learners.
TRUST_KEY = "trust_mean"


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
        taken = [key for key in info_keys if key in (*SB3_EVALUATION_ARRAYS, TRUST_KEY) and key != "successes"]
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

    def _blends(self) -> bool:
        return self.model is not None and hasattr(self.model.policy, "last_trust")

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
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
            self._trust_buffer, self._trust_running = [], {}
            if self.eval_seed is not None:
                self.eval_env.seed(restart_seed(self.eval_seed, self.num_timesteps))
        continue_training = super()._on_step()
        if evaluating and self._blends():  # (evaluations made before trust was recorded: NaN)
            missing = len(self.evaluations_timesteps) - 1 - len(self.evaluations_trust)
            self.evaluations_trust += [[np.nan] * self.n_eval_episodes for _ in range(max(missing, 0))]
            self.evaluations_trust.append(self._trust_buffer)
        if evaluating and self.log_path is not None and (self.info_keys or self._blends()):
            for key in self.info_keys:
                self.evaluations_info[key].append(self._info_buffer[key])
            self._save()
        return continue_training

    def _save(self) -> None:
        assert self.log_path is not None
        arrays: dict[str, Any] = {
            "timesteps": self.evaluations_timesteps,
            "results": self.evaluations_results,
            "ep_lengths": self.evaluations_length,
            **({"successes": self.evaluations_successes} if self.evaluations_successes else {}),
            **self.evaluations_info,
            **({TRUST_KEY: self.evaluations_trust} if self.evaluations_trust else {}),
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
        if self.evaluations_results:
            self.best_mean_reward = max(float(np.mean(r)) for r in self.evaluations_results)
            self.last_mean_reward = float(np.mean(self.evaluations_results[-1]))
        return n
