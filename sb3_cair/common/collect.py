"""
Collecting teacher feedback in an SB3 off-policy algorithm: the part CAIR, Deep TAMER and DQN-TAMER share.

:class:`FeedbackCollector` is a mixin placed before the SB3 algorithm (``class CAIR(FeedbackCollector, SAC)``).
It reads every step's feedback (:mod:`sb3_cair.common.feedback`) before anything is stored, refuses steps with
NaN or inf, lets the algorithm store the transition as SB3 does, keeps each environment's recent transitions so
that delayed feedback (``feedback_steps_ago``) can be credited to the transition it is about, and hands each
credited transition to the algorithm's :meth:`FeedbackCollector._credit`. It also saves and loads the feedback
buffer beside SB3's replay buffer (:meth:`save_replay_buffer`, :meth:`load_replay_buffer`), with the recent
transitions, so a resumed run loses nothing, and it logs the feedback rates.

An algorithm using it lists it before its SB3 algorithm (checked when the class is created), declares
``feedback_buffer_name`` (the attribute holding its feedback buffer) and ``feedback_learner`` (what learns from it,
for messages), calls :meth:`_init_feedback` first in ``__init__``, and implements ``_credit``. The mixin resets its
recent transitions in ``_setup_model`` and keeps its state out of saved models (``_excluded_save_params``) itself.
"""

from __future__ import annotations

import abc
import io
import pathlib
import pickle
import warnings
from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_cair.common.buffers import FeedbackLearnerBuffers, filled_rows_only, full_capacity
from sb3_cair.common.feedback import (
    missing_feedback_error,
    steps_ago_key,
    validate_feedback,
    validate_steps_ago,
    validate_weights,
    weights_key,
)

SelfCollector = TypeVar("SelfCollector", bound="FeedbackCollector")

#: One step's feedback for one env, as read: (value, credited offsets, their weights).
Feedback = tuple[int, tuple[int, ...], tuple[float, ...]]


class TransitionTap:
    """Stands in for the replay buffer in ``_store_transition``: forwards ``add`` and keeps what was added."""

    def __init__(self, buffer: ReplayBuffer):
        self.buffer = buffer
        self.added: tuple[Any, ...] | None = None

    def add(self, obs: Any, next_obs: Any, action: np.ndarray, reward: np.ndarray, done: np.ndarray, infos: list) -> None:
        self.buffer.add(obs, next_obs, action, reward, done, infos)
        self.added = (obs, next_obs, action, done, infos)


def starts_with(path: str | pathlib.Path | io.BufferedIOBase, magic: bytes) -> bool:
    """Whether the file at ``path`` begins with ``magic`` (False for file objects and unreadable paths)."""
    if not isinstance(path, (str, pathlib.Path)):
        return False
    try:
        with open(path, "rb") as file:
            return file.read(len(magic)) == magic
    except OSError:
        return False


def check_finite(
    new_obs: np.ndarray | dict[str, np.ndarray], reward: np.ndarray, infos: list[dict[str, Any]], algo: str
) -> None:
    """Refuse a step whose observation (terminal ones included) or reward holds NaN or inf, before it is stored:
    one such value in a replay buffer spoils every batch that samples it."""
    parts = [("observation", new_obs), ("reward", reward)]
    parts += [("terminal observation", info["terminal_observation"]) for info in infos if "terminal_observation" in info]
    for name, value in parts:
        arrays = value.values() if isinstance(value, dict) else [value]
        for array in arrays:
            array = np.asarray(array)
            if array.dtype.kind in "fc" and not np.all(np.isfinite(array)):
                raise ValueError(
                    f"The environment returned a {name} with NaN or inf ({array.tolist() if array.size <= 8 else array}); "
                    f"{algo} stores nothing of this step. Find where it comes from with SB3's VecCheckNan wrapper "
                    "(stable_baselines3.common.vec_env.VecCheckNan(venv, raise_exception=True))."
                )


def take(obs: np.ndarray | dict[str, np.ndarray], index: int) -> np.ndarray | dict[str, np.ndarray]:
    """Row ``index`` of a batched observation (kept 2-D: shape (1, ...)), copied."""
    if isinstance(obs, dict):
        return {key: np.array(value[index : index + 1]) for key, value in obs.items()}
    return np.array(obs[index : index + 1])


def check_feedback_settings(feedback_key: Any, feedback_horizon: Any) -> None:
    """The errors for a bad ``feedback_key`` or ``feedback_horizon`` (raised before SB3 builds anything)."""
    if not (isinstance(feedback_horizon, (int, np.integer)) and feedback_horizon >= 0):
        raise ValueError(f"feedback_horizon must be a non-negative integer, got {feedback_horizon!r}.")
    if not isinstance(feedback_key, str) or not feedback_key:
        raise ValueError(f"feedback_key must be a non-empty string, got {feedback_key!r}.")


def resolve_policy(algo: str, policy: Any, aliases: dict[str, type], base: type, other_algorithm: str) -> type:
    """
    The policy class ``policy`` names (a class, or one of ``aliases``), which must subclass ``base``; else a
    ValueError that says what to give (and, for a saved model, which class to load it with).
    """
    policy_class = aliases.get(policy, policy) if isinstance(policy, str) else policy
    if isinstance(policy_class, str) or not (isinstance(policy_class, type) and issubclass(policy_class, base)):
        raise ValueError(
            f"{algo} needs a {base.__name__} (or one of {sorted(aliases)}), got {policy!r}. "
            "If you are loading a saved model, the file was saved by another algorithm: "
            f"load it with that algorithm's class (e.g. {other_algorithm}.load)."
        )
    return policy_class


def merge_policy_options(algo: str, policy_kwargs: dict[str, Any] | None, options: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` with the algorithm's own policy ``options`` added; a value given both ways, differently,
    is a ValueError (give it once, as the algorithm's argument)."""
    merged = dict(policy_kwargs or {})
    for key, value in options.items():
        if key in merged and merged[key] != value:
            raise ValueError(
                f"{key}={value!r} and policy_kwargs[{key!r}]={merged[key]!r} disagree: give {key} once, "
                f"as {algo}'s own argument ({algo}(..., {key}={merged[key]!r}))."
            )
    merged.update(options)
    return merged


def buffer_class_for(observation_space: Any, flat: type, for_dict: type) -> type:
    """The feedback buffer class for ``observation_space``: ``for_dict`` for a ``Dict`` space, else ``flat``."""
    from gymnasium import spaces

    return for_dict if isinstance(observation_space, spaces.Dict) else flat


class FeedbackCollector(abc.ABC):
    """
    Mixin for an SB3 off-policy algorithm that learns from teacher feedback read from each step's ``info``
    (see the module docstring).
    """

    #: The attribute that holds the algorithm's feedback buffer (saved by :meth:`save_replay_buffer`); each algorithm
    #: declares it.
    feedback_buffer_name: ClassVar[str]
    #: What learns from that buffer, for messages (each algorithm declares it).
    feedback_learner: ClassVar[str]
    #: Attributes that are rebuilt, not saved with the model (the mixin's ``_excluded_save_params`` adds them).
    FEEDBACK_STATE: ClassVar[list[str]] = ["_recent", "_history_unknown", "_dropped_credit_warned"]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        mro = cls.__mro__
        algorithm = next((base for base in mro if base is OffPolicyAlgorithm), None)
        if algorithm is None or mro.index(FeedbackCollector) > mro.index(algorithm):
            raise TypeError(
                f"{cls.__name__} must list FeedbackCollector before its Stable-Baselines3 off-policy algorithm, as in "
                f"class {cls.__name__}(FeedbackCollector, SAC): otherwise the algorithm's own methods bypass the "
                "mixin's (feedback is never read or stored)."
            )
        if not getattr(cls._credit, "__isabstractmethod__", False):  # a concrete algorithm declares its names
            for name in ("feedback_buffer_name", "feedback_learner"):
                if not isinstance(getattr(cls, name, None), str):
                    raise TypeError(f"{cls.__name__} must declare {name} (a string): see FeedbackCollector.")

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        self._reset_recent(self.n_envs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *self.FEEDBACK_STATE]  # type: ignore[misc]

    feedback_key: str
    feedback_horizon: int
    n_envs: int
    replay_buffer: ReplayBuffer | None
    verbose: int
    device: Any
    env: Any

    def _init_feedback(self, feedback_key: str, feedback_horizon: int) -> None:
        """Check and set the feedback settings; call it first in the constructor (before SB3 builds anything)."""
        check_feedback_settings(feedback_key, feedback_horizon)
        self.feedback_key = feedback_key
        self.feedback_horizon = int(feedback_horizon)
        self._recent: list[deque] = []
        self._history_unknown = False  # True after load, until load_replay_buffer restores the recent transitions
        self._dropped_credit_warned = False
        self._reset_feedback_stats()

    def _reset_recent(self, n_envs: int) -> None:
        self._recent = [deque(maxlen=self.feedback_horizon + 1) for _ in range(n_envs)]

    def _reset_feedback_stats(self) -> None:
        self._steps_seen = 0
        self._feedback_seen = 0
        self._positive_seen = 0

    def _record_feedback_stats(self, logger: Any) -> None:
        """Log the feedback rates since the last call (rollout/feedback_rate, approved_frac, feedback_positive_frac)."""
        if self._steps_seen > 0:
            logger.record("rollout/feedback_rate", self._feedback_seen / self._steps_seen)
            # The share of steps whose acted action the teacher approved (+1), silent steps included.
            logger.record("rollout/approved_frac", self._positive_seen / self._steps_seen)
        if self._feedback_seen > 0:
            logger.record("rollout/feedback_positive_frac", self._positive_seen / self._feedback_seen)
        self._reset_feedback_stats()

    @property
    def _algo_name(self) -> str:
        return type(self).__name__

    # ------------------------------------------------------------------ reading and crediting

    def _read_feedback(self, infos: list[dict[str, Any]]) -> list[Feedback]:
        """Validate every env's feedback before anything is stored: (value, offsets, weights) per env."""
        key, offsets_key, w_key = self.feedback_key, steps_ago_key(self.feedback_key), weights_key(self.feedback_key)
        result = []
        for i, info in enumerate(infos):
            where = f" (env {i})" if len(infos) > 1 else ""
            if key not in info:
                raise missing_feedback_error(key, where, self._algo_name)
            value = validate_feedback(info[key], key, where)
            offsets = validate_steps_ago(info.get(offsets_key), offsets_key, self.feedback_horizon, where)
            weights = validate_weights(info.get(w_key), w_key, len(offsets), where)
            if value != 0:
                # The transition being stored now is offset 0, hence the +1.
                available = len(self._recent[i]) + 1 if i < len(self._recent) else 1
                if max(offsets) >= available:
                    if not self._history_unknown:
                        raise ValueError(
                            f"info[{offsets_key!r}]{where} = {info.get(offsets_key)!r} refers to a transition before "
                            f"the first one this learner saw ({available - 1} earlier transitions are known). If this "
                            "model was loaded to resume training, load its replay buffer too "
                            "(model.load_replay_buffer(path)), which brings back the recent transitions."
                        )
                    known = [(offset, weight) for offset, weight in zip(offsets, weights, strict=True) if offset < available]
                    if not self._dropped_credit_warned:
                        warnings.warn(
                            f"info[{offsets_key!r}]{where} = {info.get(offsets_key)!r} credits transitions from before "
                            "this model was loaded, which are unknown (the replay buffer was not loaded): that "
                            "feedback is dropped. Load the replay buffer with the model to keep it. (Warned once.)"
                        )
                        self._dropped_credit_warned = True
                    offsets = tuple(offset for offset, _ in known)
                    weights = tuple(weight for _, weight in known)
            result.append((value, offsets, weights))
        return result

    @abc.abstractmethod
    def _credit(
        self, obs: Any, next_obs: Any, action: np.ndarray, feedback: int, done: Any, info: dict, weight: float
    ) -> None:
        """Store one transition the teacher's ``feedback`` is about (``weight``: its share of that feedback)."""

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        feedback = self._read_feedback(infos)
        check_finite(new_obs, reward, infos, self._algo_name)
        tap = TransitionTap(replay_buffer)
        # SB3's own storing (unnormalized observations, terminal observations) writes the reward buffer.
        super()._store_transition(tap, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]
        assert tap.added is not None
        obs, next_obs, action, done, added_infos = tap.added
        if len(self._recent) != len(infos):
            self._reset_recent(len(infos))
        for i, (value, offsets, weights) in enumerate(feedback):
            self._recent[i].append((take(obs, i), take(next_obs, i), np.array(action[i : i + 1]), done[i], added_infos[i]))
            if value == 0:
                continue
            self._feedback_seen += 1
            self._positive_seen += int(value > 0)
            for offset, weight in zip(offsets, weights, strict=True):
                o, no, a, d, info = self._recent[i][-1 - offset]
                self._credit(o, no, a, value, d, info, weight)
        self._steps_seen += len(infos)

    # ------------------------------------------------------------------ saving

    @classmethod
    def load(  # type: ignore[no-untyped-def]
        cls: type[SelfCollector],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfCollector:
        """
        Load a model saved by ``save`` (SB3's ``load``; the file is a zip archive holding a pickle: load only files
        you trust). A replay-buffer pickle given by mistake gets an error that says what to do with it.
        """
        try:
            model = super().load(  # type: ignore[misc]
                path,
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        except ValueError as error:
            if "wasn't a zip-file" in str(error) and starts_with(path, pickle.PROTO):
                raise ValueError(
                    f"{path} is a pickle, not a saved model (a zip archive): replay buffers, written by "
                    "save_replay_buffer, are loaded into a model with model.load_replay_buffer(path)."
                ) from None
            raise
        # Transitions seen before the save are unknown until load_replay_buffer brings them back: feedback
        # that a delayed teacher credits to them is dropped (with one warning) rather than refused.
        model._history_unknown = True
        return model

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """
        Save both replay buffers (every transition with the environment reward, and the feedback transitions) and
        the recent transitions that delayed feedback may still be credited to, as one pickle file.

        :param path: file to write (created with its folders if needed)
        """
        assert self.replay_buffer is not None, "The replay buffer is not defined"
        recent = [list(r) for r in self._recent]
        buffers = FeedbackLearnerBuffers(self.replay_buffer, getattr(self, self.feedback_buffer_name), recent,
                                        algo=self._algo_name, feedback_buffer_name=self.feedback_buffer_name)  # fmt: skip
        with filled_rows_only(self.replay_buffer, getattr(self, self.feedback_buffer_name)):  # (not the empty rows)
            save_to_pkl(path, buffers, self.verbose)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """
        Load what :meth:`save_replay_buffer` wrote. A plain SB3 replay buffer (e.g. saved by SAC or DQN) is
        accepted for the reward learner, with a warning; the feedback buffer is then left as it is. The file is a
        pickle, read with SB3's ``load_from_pkl``: load only files you trust.

        :param path: the pickle file
        :param truncate_last_traj: as in SB3 (only for a ``HerReplayBuffer``)
        """
        name = self._algo_name
        try:
            loaded = load_from_pkl(path, self.verbose)
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, IndexError, TypeError) as error:
            kind = f"a zip archive (a saved model? load it with {name}.load)" if starts_with(path, b"PK") else "not a pickle"
            raise ValueError(
                f"{path} is {kind}: it could not be read as replay buffers ({type(error).__name__}: {error}). "
                f"Give a file written by {name}.save_replay_buffer (or by SB3's save_replay_buffer)."
            ) from None
        feedback_buffer = getattr(self, self.feedback_buffer_name)
        if isinstance(loaded, FeedbackLearnerBuffers):
            written_for = getattr(loaded, "feedback_buffer_name", None)  # (None in older files: the kind check below)
            if written_for is not None and written_for != self.feedback_buffer_name:
                raise ValueError(
                    f"{path} holds {loaded.algo}'s buffers (its feedback buffer is its {written_for!r}), not {name}'s: "
                    f"give a file written by {name}.save_replay_buffer."
                )
            env_buffer, feedback_buffer, recent = loaded.env, loaded.feedback, loaded.recent
        elif isinstance(loaded, ReplayBuffer):
            warnings.warn(
                f"{path} holds a single SB3 replay buffer, not {name}'s pair of buffers: it is loaded as the "
                f"reward learner's buffer and the {self.feedback_learner}'s buffer is left as it is."
            )
            recent = [list(r) for r in self._recent]
            env_buffer = loaded
        else:
            raise ValueError(
                f"{path} does not hold replay buffers (found {type(loaded).__name__}); "
                f"give a file written by {name}.save_replay_buffer (or by SB3's save_replay_buffer)."
            )
        self._check_loaded_feedback_buffer(feedback_buffer, path)
        for buffer in (env_buffer, feedback_buffer):
            full_capacity(buffer)  # (saved with its filled rows only)
        if isinstance(env_buffer, HerReplayBuffer):
            assert self.env is not None, "You must pass an environment at load time when using `HerReplayBuffer`"
            env_buffer.set_env(self.env)
            if truncate_last_traj:
                env_buffer.truncate_last_trajectory()
        for buffer in (env_buffer, feedback_buffer):
            buffer.device = self.device  # as SB3 does (GH#1561)
        self.replay_buffer = env_buffer
        setattr(self, self.feedback_buffer_name, feedback_buffer)
        self._recent = [deque(r, maxlen=self.feedback_horizon + 1) for r in recent]
        self._history_unknown = False

    def _check_loaded_feedback_buffer(self, buffer: Any, path: Any) -> None:  # noqa: B027  (an optional hook)
        """Refuse a feedback buffer of the wrong kind (subclasses say which kind they need)."""
