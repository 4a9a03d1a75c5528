"""
Checkpoints that a kill cannot corrupt, and resuming from the latest one in one call.

A CAIR run with a person teaching cannot be repeated, and a run on a cluster is killed and restarted as a
matter of course. :class:`AtomicCheckpointCallback` saves the model, both replay buffers (with the recent
transitions that delayed feedback may still be credited to) and the ``VecNormalize`` statistics; every file is
written under a temporary name and renamed into place, and a small manifest naming the files of the latest
complete checkpoint is written (the same way) last. A kill at any moment leaves the previous checkpoint whole.
:func:`load_latest_checkpoint` loads what the manifest names::

    from sb3_cair.common.checkpoints import AtomicCheckpointCallback, load_latest_checkpoint

    model = load_latest_checkpoint("checkpoints/", env=env)  # None when there is no checkpoint yet
    if model is None:
        model = CAIR("MlpPolicy", env, seed=0)
    remaining = 100_000 - model.num_timesteps
    model.learn(remaining, callback=AtomicCheckpointCallback(5_000, "checkpoints/"), reset_num_timesteps=False)

A checkpoint is taken between two of the learner's collection rounds, after the gradient steps of the last one:
the model, its step counters and its buffers then describe the same moment, the one an uninterrupted run
reaches when ``learn`` returns. Resumed with the same seed, a run continues as a run that saved and loaded at
that step would (``tests/test_resume.py`` checks it bit for bit on CPU). The environment is reset on resume:
the episode that was running when the run was killed is cut there, as with any load.

With ``restart=True`` a checkpoint is also a *restart point*: right after writing it, the run reseeds its random
generators and resets its environment from ``(seed, step)`` (:func:`restart`), exactly as a run resumed from the
checkpoint does before it goes on. A run killed and resumed then makes the same steps, updates and evaluations as
one that ran through (on CPU; ``tests/test_benchmarks.py`` checks a benchmark cell that way). Environments whose
physics keeps a history across resets (Gymnasium's BipedalWalker) get a new physics world at each restart point
and seeded evaluation (:func:`fresh_physics`); ``tests/test_resume.py`` checks a resumed run on BipedalWalker-v3.
The price is an episode cut at each checkpoint (none where episodes end there, as Robot Push Multi's 100-step
episodes do at multiples of 100 steps).

The files are SB3's: a zip archive holding pickles (the model) and pickles (buffers, statistics). Load only
checkpoints you trust.
"""

from __future__ import annotations

import importlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

MANIFEST_SUFFIX = "_latest.json"


def checkpoint_paths(save_path: str | os.PathLike, name_prefix: str, num_timesteps: int) -> dict[str, Path]:
    """The files of one checkpoint (named as SB3's ``CheckpointCallback`` names them): model, replay buffer,
    ``VecNormalize`` statistics."""
    folder = Path(save_path)
    return {
        "model": folder / f"{name_prefix}_{num_timesteps}_steps.zip",
        "replay_buffer": folder / f"{name_prefix}_replay_buffer_{num_timesteps}_steps.pkl",
        "vecnormalize": folder / f"{name_prefix}_vecnormalize_{num_timesteps}_steps.pkl",
    }


def restart_seed(seed: int | None, num_timesteps: int) -> int:
    """The seed a run restarts from at a restart point: a function of the run's seed and the step count only."""
    return int((int(seed or 0) * 1_000_003 + int(num_timesteps)) % 2**31)


def fresh_physics(vec_env: VecEnv) -> int:
    """
    Give each environment of ``vec_env`` whose physics keeps a history across resets a new physics world, so that
    its next seeded reset starts the episode a newly made environment would; return how many were renewed.

    Gymnasium's BipedalWalker (``BipedalWalker-v3``, ``BipedalWalkerHardcore-v3``) makes its Box2D world once, in
    ``__init__``, and on reset only destroys and recreates the bodies in it. Box2D's broad phase keeps the history
    of what was created and destroyed, contacts are then found and solved in another order, and an episode drifts
    from the one a new environment plays with the same seed and actions (measured with Gymnasium 1.4: 10 of 20
    seeded episodes of random actions, most within their first 80 steps, after 20,000 steps of play). LunarLander
    makes a new world on every reset and needs nothing. Restart points and seeded evaluations call this before
    they reset, so a resumed run on BipedalWalker-v3 makes the steps and evaluations of one that ran through.

    Only environments in this process can be renewed (``DummyVecEnv``'s); with a ``SubprocVecEnv`` a warning says
    that a resumed run may drift from one that ran through. The next ``reset`` rebuilds the episode.
    """
    base = vec_env.unwrapped
    envs = getattr(base, "envs", None)
    if envs is None:
        if any(name.startswith("BipedalWalker") for name in _env_ids(base)):
            warnings.warn(
                f"{type(base).__name__} runs its environments in other processes, where their Box2D worlds cannot "
                "be renewed: a run resumed on BipedalWalker may drift from one that ran through. Use a DummyVecEnv "
                "(the zoo's --vec-env dummy) for exact resumes.",
                stacklevel=2,
            )
        return 0
    renewed = 0
    for env in envs:
        walker = env.unwrapped
        if _is_bipedal_walker(walker):
            import Box2D

            walker._destroy()  # the bodies of the old world (nothing if it was never reset)
            walker.world = Box2D.b2World()  # as BipedalWalker.__init__ makes it
            renewed += 1
    return renewed


def _is_bipedal_walker(env: Any) -> bool:
    from gymnasium.error import DependencyNotInstalled

    try:
        from gymnasium.envs.box2d.bipedal_walker import BipedalWalker
    except (ImportError, DependencyNotInstalled):  # Box2D is not installed, so no environment here uses it
        return False
    return isinstance(env, BipedalWalker)


def _env_ids(vec_env: VecEnv) -> list[str]:
    try:
        specs = vec_env.get_attr("spec")
    except AttributeError:  # an env that is not a Gymnasium Env
        return []
    return [spec.id for spec in specs if spec is not None]


def reseed_for_restart(model: Any, seed: int) -> None:
    """What every run going on from a restart point does first: ``model.set_random_seed(seed)`` and a new physics
    world where its env keeps one (:func:`fresh_physics`). The env's next reset starts the run's next episode."""
    model.set_random_seed(seed)
    fresh_physics(model.env)


def restart(model: Any, seed: int) -> None:
    """
    Make ``model`` go on from here as a run loaded from a checkpoint goes on: its random generators (Python,
    NumPy, torch, its action space and env) seeded with ``seed``, the last episode of a ``HerReplayBuffer`` closed
    (SB3's load does it), the environment reset on a new physics world where it keeps one (:func:`fresh_physics`),
    and gSDE's noise drawn again. A resumed run calls :func:`reseed_for_restart` before ``learn``, whose first
    steps do the rest.
    """
    reseed_for_restart(model, seed)
    if isinstance(getattr(model, "replay_buffer", None), HerReplayBuffer):
        model.replay_buffer.truncate_last_trajectory()
    model._last_obs = model.env.reset()
    model._last_episode_starts = np.ones((model.env.num_envs,), dtype=bool)
    if model._vec_normalize_env is not None:
        model._last_original_obs = model._vec_normalize_env.get_original_obs()
    if getattr(model, "use_sde", False):
        model.actor.reset_noise(model.env.num_envs)


def _replace_atomically(write: Any, final: Path) -> None:
    """Call ``write(temporary_path)``, then rename the temporary file to ``final`` (atomic on POSIX and Windows)."""
    temporary = final.with_name(f"{final.stem}.partial{final.suffix}")  # keeps the extension SB3's savers expect
    write(str(temporary))
    os.replace(temporary, final)


class AtomicCheckpointCallback(CheckpointCallback):
    """
    SB3's :class:`~stable_baselines3.common.callbacks.CheckpointCallback`, made safe to kill and easy to resume
    (see the module's docstring). Replay buffers and ``VecNormalize`` statistics are saved by default.

    :param save_freq: take a checkpoint every ``save_freq`` environment steps (all envs together)
    :param save_path: folder of the checkpoints
    :param name_prefix: prefix of the files (``<prefix>_<steps>_steps.zip``, ``<prefix>_latest.json``, ...)
    :param save_replay_buffer: also save the replay buffers (CAIR: both learners', in one file)
    :param save_vecnormalize: also save the ``VecNormalize`` statistics, if the model's env has them
    :param keep_last: how many checkpoints to keep (older ones are deleted once a newer one is complete);
        ``None`` keeps all
    :param restart: make each checkpoint a restart point (see the module's docstring): a run resumed from it
        makes the same steps and evaluations as this one
    :param verbose: 2 prints each checkpoint
    """

    def __init__(
        self,
        save_freq: int,
        save_path: str | os.PathLike,
        name_prefix: str = "cair",
        save_replay_buffer: bool = True,
        save_vecnormalize: bool = True,
        keep_last: int | None = 2,
        restart: bool = False,
        verbose: int = 0,
    ):
        if not (isinstance(save_freq, int) and save_freq > 0):
            raise ValueError(f"save_freq must be a positive number of steps, got {save_freq!r}.")
        if keep_last is not None and not (isinstance(keep_last, int) and keep_last >= 1):
            raise ValueError(f"keep_last must be None (keep all) or an integer >= 1, got {keep_last!r}.")
        super().__init__(save_freq, str(save_path), name_prefix, save_replay_buffer, save_vecnormalize, verbose)
        self.keep_last = keep_last
        self.restart = restart
        self._next_checkpoint = save_freq
        self._saved: list[list[Path]] = []

    def _init_callback(self) -> None:
        super()._init_callback()
        # A resumed model starts with its step count: the next checkpoint is the next multiple of save_freq.
        self._next_checkpoint = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq

    def _on_step(self) -> bool:
        return True  # checkpoints are taken between collection rounds, see _on_rollout_start

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self._next_checkpoint:
            self.save_checkpoint()
            if self.restart:
                restart(self.model, restart_seed(self.model.seed, self.model.num_timesteps))
            self._next_checkpoint = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq

    def save_checkpoint(self) -> Path:
        """Take a checkpoint now; return the manifest's path."""
        folder = Path(self.save_path)
        paths = checkpoint_paths(folder, self.name_prefix, self.model.num_timesteps)
        vec_normalize = self.model.get_vec_normalize_env()
        writers = {
            "model": self.model.save,
            "replay_buffer": self.model.save_replay_buffer  # type: ignore[attr-defined]
            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None
            else None,
            "vecnormalize": vec_normalize.save if self.save_vecnormalize and vec_normalize is not None else None,
        }
        files: dict[str, str | None] = {}
        written: list[Path] = []
        for part, write in writers.items():  # the model first
            files[part] = None
            if write is not None:
                _replace_atomically(write, paths[part])
                files[part] = paths[part].name
                written.append(paths[part])
        manifest = folder / f"{self.name_prefix}{MANIFEST_SUFFIX}"
        algo = type(self.model)
        record: dict[str, Any] = {"num_timesteps": int(self.model.num_timesteps), **files,
                                  "algo": f"{algo.__module__}:{algo.__qualname__}"}  # fmt: skip
        if self.restart:  # a resumed run reseeds with it (restart)
            record["restart_seed"] = restart_seed(self.model.seed, self.model.num_timesteps)
        _replace_atomically(lambda path: Path(path).write_text(json.dumps(record, indent=1)), manifest)
        if self.verbose >= 2:
            print(f"Checkpoint at {self.model.num_timesteps} steps: {', '.join(p.name for p in written)}")
        self._saved.append(written)
        if self.keep_last is not None:
            while len(self._saved) > self.keep_last:
                for path in self._saved.pop(0):
                    path.unlink(missing_ok=True)
        return manifest


def latest_checkpoint(save_path: str | os.PathLike, name_prefix: str = "cair") -> dict[str, Any] | None:
    """
    The latest complete checkpoint in ``save_path``: ``num_timesteps``, the paths of ``model``, ``replay_buffer`` and
    ``vecnormalize`` (``None`` where not saved), ``restart_seed`` (``None`` unless it is a restart point) and
    ``algo``, the class that saved it as ``"module:Class"`` (``None`` in older manifests); ``None`` if there is no
    checkpoint.

    :raises ValueError: if the manifest is not one :class:`AtomicCheckpointCallback` wrote, or names a missing file
    """
    folder = Path(save_path)
    manifest = folder / f"{name_prefix}{MANIFEST_SUFFIX}"
    if not manifest.exists():
        return None
    try:
        record = json.loads(manifest.read_text())
        steps = int(record["num_timesteps"])
        names = {key: record[key] for key in ("model", "replay_buffer", "vecnormalize")}
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(
            f"{manifest} is not a checkpoint manifest written by AtomicCheckpointCallback ({error!r}); "
            "delete it or point to another folder."
        ) from None
    paths = {key: (folder / name if name else None) for key, name in names.items()}
    missing = [str(path) for path in paths.values() if path is not None and not path.exists()]
    if missing:
        raise ValueError(f"{manifest} names files that are not there: {missing}; were they moved or deleted?")
    seed = record.get("restart_seed")
    algo = record.get("algo")
    if algo is not None and not isinstance(algo, str):
        raise ValueError(f"{manifest}: 'algo' must name a class as 'module:Class', got {algo!r}.")
    return {"num_timesteps": steps, **paths, "restart_seed": int(seed) if seed is not None else None, "algo": algo}


def algorithm_class(name: str) -> type[BaseAlgorithm]:
    """The algorithm class a manifest names (``"module:Class"``); only subclasses of SB3's ``BaseAlgorithm``."""
    module_name, _, qualname = name.partition(":")
    try:
        value: Any = importlib.import_module(module_name)
        for part in qualname.split("."):
            value = getattr(value, part)
    except (ImportError, AttributeError, ValueError) as error:
        raise ValueError(
            f"the checkpoint was saved by {name!r}, which cannot be imported here ({error}); install the package "
            "that defines it, or pass algo= to load_latest_checkpoint."
        ) from None
    if not (isinstance(value, type) and issubclass(value, BaseAlgorithm)):
        raise ValueError(f"the checkpoint names {name!r}, which is not a Stable-Baselines3 algorithm class.")
    return value


def load_latest_checkpoint(
    save_path: str | os.PathLike,
    env: GymEnv | None = None,
    name_prefix: str = "cair",
    algo: type | None = None,
    **load_kwargs: Any,
) -> Any | None:
    """
    Load the model and replay buffers of the latest complete checkpoint in ``save_path`` (``None`` if none).

    With ``VecNormalize``, load its statistics into your env first
    (``VecNormalize.load(latest_checkpoint(save_path)["vecnormalize"], venv)``) and pass that env.

    :param save_path: the folder given to :class:`AtomicCheckpointCallback`
    :param env: the environment to continue on
    :param name_prefix: the callback's ``name_prefix``
    :param algo: the class that saved the model (default: the one the manifest records; manifests written before
        it recorded one need it)
    :param load_kwargs: passed to ``algo.load``
    """
    checkpoint = latest_checkpoint(save_path, name_prefix)
    if checkpoint is None:
        return None
    if algo is None:
        if checkpoint["algo"] is None:
            raise ValueError(
                f"the checkpoint in {save_path} does not record which algorithm saved it (an older manifest): "
                "pass algo= (e.g. algo=CAIR)."
            )
        algo = algorithm_class(checkpoint["algo"])
    model = algo.load(checkpoint["model"], env=env, **load_kwargs)  # type: ignore[attr-defined]
    if checkpoint["replay_buffer"] is not None:
        model.load_replay_buffer(checkpoint["replay_buffer"])
    if checkpoint["restart_seed"] is not None and env is not None:
        reseed_for_restart(model, checkpoint["restart_seed"])  # a restart point: go on as the run that wrote it
    return model
