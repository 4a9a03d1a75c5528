"""
rl-zoo3's ExperimentManager with checkpoints that survive a kill (used by ``sb3_cair.train``).

The zoo's ``--save-freq`` saves the model alone (its ``--save-replay-buffer`` writes the buffer only at the end of
a run), so a run killed midway loses its replay buffers and ``VecNormalize`` statistics, and ``--trained-agent``
restarts the step count. Here ``--save-freq`` takes :class:`~sb3_cair.common.checkpoints.AtomicCheckpointCallback`
checkpoints (model, ``VecNormalize`` statistics, and with ``--save-replay-buffer`` the replay buffers; each file
written then renamed; ``rl_model_latest.json`` names the newest). Giving one of these checkpoints as
``--trained-agent`` resumes the run: its buffers and statistics are loaded, the step count goes on from the
checkpoint, and training stops at the same ``-n`` total as the run that was killed; the evaluations the killed
run had made by its checkpoint are kept in the new run's ``evaluations.npz``.

With ``--exact-resume`` (an option of ``sb3_cair.train``, not of the zoo) each checkpoint is a restart point
(:func:`~sb3_cair.common.checkpoints.restart`) and each evaluation's episodes are seeded from the step count, so
a run killed and resumed makes the same evaluations as one that ran through; ``--keep-checkpoints N`` keeps only
the last N checkpoints (the zoo keeps all). ``benchmarks/run.py`` runs its long cells this way.

Evaluations use :class:`~sb3_cair.common.evaluation.InfoEvalCallback`: beside the success rate they record the
entry's ``monitor_kwargs`` ``info_keywords`` (on Robot Push Multi, what happened to the ball). With
``--final-eval-episodes N`` (also ``sb3_cair.train``'s own), the trained model is evaluated once more at the end on
N episodes no periodic evaluation plays (:func:`~sb3_cair.common.evaluation.final_evaluation`; for CAIR each learner
alone too), written to ``final_evaluation.json`` beside the model: a success rate with a Wilson interval.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization

from sb3_cair.common.checkpoints import (
    AtomicCheckpointCallback,
    checkpoint_paths,
    latest_checkpoint,
    reseed_for_restart,
    restart_seed,
)
from sb3_cair.common.evaluation import InfoEvalCallback, final_evaluation_record

PREFIX = "rl_model"  # the zoo's name for its checkpoints


def checkpoint_of(trained_agent: str) -> dict[str, Any] | None:
    """The checkpoint record of ``trained_agent`` if it is a checkpoint of :class:`AtomicCheckpointCallback`."""
    path = Path(trained_agent)
    match = re.fullmatch(rf"{PREFIX}_(\d+)_steps\.zip", path.name)
    if not trained_agent or match is None or not (path.parent / f"{PREFIX}_latest.json").exists():
        return None
    steps = int(match.group(1))
    latest = latest_checkpoint(path.parent, PREFIX)  # a malformed manifest says so
    parts = checkpoint_paths(path.parent, PREFIX, steps)
    restarts = latest is not None and latest["restart_seed"] is not None  # the run wrote restart points
    return {"num_timesteps": steps, "restarts": restarts, **{k: (p if p.exists() else None) for k, p in parts.items()}}


class CheckpointingExperimentManager(ExperimentManager):
    """The zoo's ExperimentManager, with kill-safe checkpoints and resuming from them (see the module)."""

    #: ``--exact-resume``: checkpoints are restart points and evaluations are seeded from the step count
    exact_resume: bool = False
    #: ``--keep-checkpoints``: how many checkpoints to keep (``None``: all, as the zoo)
    keep_checkpoints: int | None = None
    #: ``--final-eval-episodes``: episodes of the final evaluation (0: none, as the zoo)
    final_eval_episodes: int = 0

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.resume_from = checkpoint_of(self.trained_agent) if self.continue_training else None

    def read_hyperparameters(self) -> Any:
        # The zoo prints the entry's n_timesteps and saves it in config.yml even when -n sets another budget: the
        # banner and the record say the budget this run has.
        if self.n_timesteps > 0:
            self.custom_hyperparams = {**(self.custom_hyperparams or {}), "n_timesteps": self.n_timesteps}
        return super().read_hyperparameters()

    def create_callbacks(self) -> None:
        import rl_zoo3.exp_manager as zoo_exp_manager

        def eval_callback(eval_env: VecEnv, **kwargs: Any) -> InfoEvalCallback:
            # Called after the zoo made the eval env, so monitor_kwargs is final (the zoo sets it for robotics envs).
            keys = tuple((self.monitor_kwargs or {}).get("info_keywords", ()))
            eval_seed = (self.seed or 0) if self.exact_resume else None
            return InfoEvalCallback(eval_env, info_keys=keys, eval_seed=eval_seed, **kwargs)

        zoo_eval_callback = zoo_exp_manager.EvalCallback
        zoo_exp_manager.EvalCallback = eval_callback  # type: ignore[assignment, misc]
        try:
            super().create_callbacks()
        finally:
            zoo_exp_manager.EvalCallback = zoo_eval_callback  # type: ignore[misc]
        self.callbacks = [
            AtomicCheckpointCallback(
                callback.save_freq * self.n_envs,  # the zoo divided it by n_envs for SB3's per-call count
                callback.save_path,
                name_prefix=PREFIX,
                save_replay_buffer=self.save_replay_buffer,
                save_vecnormalize=True,
                keep_last=self.keep_checkpoints,  # None as the zoo: every checkpoint stays
                restart=self.exact_resume,
                verbose=callback.verbose + 1,
            )
            if type(callback) is CheckpointCallback
            else callback
            for callback in self.callbacks
        ]

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        if self.resume_from is None or self.resume_from["vecnormalize"] is None:
            return super()._maybe_normalize(env, eval_env)
        print(f"Loading the checkpoint's VecNormalize stats ({self.resume_from['vecnormalize'].name})")
        env = VecNormalize.load(str(self.resume_from["vecnormalize"]), env)
        if eval_env:
            env.training, env.norm_reward = False, False
        return env

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> Any:
        model: Any = super()._load_pretrained_agent(hyperparams, env)
        if self.resume_from is not None:
            if self.resume_from["replay_buffer"] is not None:
                print(f"Loading the checkpoint's replay buffer ({self.resume_from['replay_buffer'].name})")
                model.load_replay_buffer(str(self.resume_from["replay_buffer"]))
            else:
                print("The checkpoint has no replay buffer (train with --save-replay-buffer to keep it)")
        return model

    def learn(self, model: Any) -> None:
        if self.resume_from is None:
            return super().learn(model)
        # Resuming: the step count goes on from the checkpoint, up to the run's -n total.
        self.n_timesteps = max(self.n_timesteps - model.num_timesteps, 0)
        if self.resume_from["restarts"]:  # go on as the run that wrote the checkpoint did (see restart)
            reseed_for_restart(model, restart_seed(model.seed, model.num_timesteps))
        earlier = Path(self.trained_agent).parent / "evaluations.npz"
        for callback in self.callbacks:
            if isinstance(callback, InfoEvalCallback) and earlier.exists():
                kept = callback.resume(earlier, model.num_timesteps)
                print(f"Keeping the {kept} evaluations made up to the checkpoint ({earlier})")
        base = type(model)

        class Resuming(base):  # type: ignore[misc, valid-type]
            def learn(self, total_timesteps: int, **kwargs: Any) -> Any:
                return base.learn(self, total_timesteps, **{**kwargs, "reset_num_timesteps": False})

        # (A class swap rather than an instance attribute: checkpoints taken during learn pickle the instance.)
        model.__class__ = Resuming
        try:
            super().learn(model)
        finally:
            model.__class__ = base

    def save_trained_model(self, model: Any) -> None:
        super().save_trained_model(model)
        if self.final_eval_episodes:
            write_final_evaluation(self, model)


def write_final_evaluation(manager: CheckpointingExperimentManager, model: Any) -> Path:
    """Evaluate the trained model on ``manager.final_eval_episodes`` fresh episodes (an eval env made as the zoo makes
    its own, with the training env's normalization) and write ``final_evaluation.json`` beside the model."""
    eval_env = manager.create_envs(1, eval_env=True, no_log=True)
    if isinstance(eval_env, VecNormalize):
        sync_envs_normalization(model.get_env(), eval_env)
    keys = tuple((manager.monitor_kwargs or {}).get("info_keywords", ()))
    record = final_evaluation_record(model, eval_env, manager.final_eval_episodes, manager.seed or 0, keys)
    eval_env.close()
    path = Path(manager.save_path) / "final_evaluation.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    shown = {name: round(r["success_rate"] if "success_rate" in r else r["mean_return"], 3)
             for name, r in record.items() if isinstance(r, dict)}  # fmt: skip
    print(f"Final evaluation ({manager.final_eval_episodes} episodes): {shown}; written to {path}")
    return path
