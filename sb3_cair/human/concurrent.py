"""
Learning beside acting, for a person watching: :class:`ConcurrentLearner` runs an off-policy model's gradient
updates in a learner thread while the calling thread steps the environment at the person's pace, as SERL and
HIL-SERL split actor and learner on real robots.

SB3's ``learn`` alternates: it collects ``train_freq`` steps, then makes ``gradient_steps`` updates while the
environment waits (the robot on the page freezes for as long as they take: 64 updates every 64 steps are seconds
on a small, busy CPU). Here the model's own loop still collects (with its callbacks, buffers, logging and
checkpoints unchanged) but makes no update itself; the learner thread calls the model's own ``train`` one update
at a time on the same replay buffers, keeping up to ``updates_per_step`` updates per environment step (by default
the entry's ``gradient_steps / train_freq``), as far as the machine lets it. The acting thread never waits for an
update: it acts with its own copy of the policy (:attr:`ConcurrentLearner.acting_policy`; SB3's policies keep
per-call state, such as the last action distribution, so two threads cannot share one), into which the learner
publishes its weights after an update at most every ``publish_every`` seconds, under a lock held for the copy only.
The replay buffers are shared (the actor appends, the learner samples, as in Hogwild!), and the logger's calls are
locked. A model whose per-step hook changes its networks (DQN's target update and DQN-TAMER's updates of H, in
``_on_step``) runs that hook under a lock the learner's updates hold too: gradient clipping over all of a policy's
parameters in one thread while the other sets H's gradients would corrupt memory. SAC and CAIR have no such hook,
so their actor takes no lock. How many updates each step got is measured
(:meth:`ConcurrentLearner.stats`, logged as ``live/updates_per_step``): on a slow machine it falls below the asked
ratio instead of slowing the robot.

The updates interleave with the steps by timing, so a concurrent run is not bit-reproducible from its seed. What a
person taught is: the session file records every transition and its feedback, and
:func:`~sb3_cair.human.session.add_session_feedback` rebuilds the same feedback buffer from it.
"""

from __future__ import annotations

import contextlib
import copy
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

from sb3_cair.human.source import HOLDS

#: The logger's methods both threads call (locked: a dump must not iterate while an update records).
LOGGER_METHODS = ("record", "record_mean", "dump")


def default_updates_per_step(model: OffPolicyAlgorithm) -> float:
    """The ratio the model's settings ask for: ``gradient_steps`` per ``train_freq`` steps (-1: one per step)."""
    train_freq = model.train_freq
    assert isinstance(train_freq, TrainFreq)  # (SB3 converts the setting when the model is built)
    if train_freq.unit != TrainFrequencyUnit.STEP:
        return 1.0  # an episode-wise train_freq: one update per step collected, as gradient_steps=-1 does
    gradient_steps = model.gradient_steps
    return 1.0 if gradient_steps < 0 else gradient_steps / train_freq.frequency


class _ActingView:
    """The model as the acting thread sees it: its attributes, but the acting copy of the policy."""

    def __init__(self, model: OffPolicyAlgorithm, policy: Any):
        self.__dict__["_model"], self.__dict__["policy"] = model, policy

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["_model"], name)


class _Watch(BaseCallback):
    """Wakes the learner after every step, and stops training when the learner failed."""

    def __init__(self, learner: ConcurrentLearner):
        super().__init__()
        self.learner = learner

    def _on_training_start(self) -> None:  # after SB3 has (re)set num_timesteps and its logger
        model = self.learner.model
        self.learner._counted_from = max(model.learning_starts, model.num_timesteps)  # updates are owed from here
        self.learner._lock_logger(model.logger)

    def _on_step(self) -> bool:
        self.learner._wake.set()
        self.learner._wait_for_updates()
        return self.learner.error is None

    def _on_rollout_end(self) -> None:
        self.logger.record("live/updates_per_step", self.learner.stats()["updates_per_step"])


class ConcurrentLearner:
    """
    Trains ``model`` with its gradient updates in a learner thread (see the module docstring).

    :param model: an off-policy model of SB3 or of this package (CAIR, SAC, DQN-TAMER, ...)
    :param updates_per_step: updates per environment step to keep up to (after ``learning_starts``); default
        :func:`default_updates_per_step`
    :param publish_every: seconds between publications of the learner's weights to the acting policy (at most)
    :param actor_late: a function that says whether the acting thread is behind its pace (e.g. a
        :class:`~sb3_cair.human.HumanTeacher`'s ``lagging``): while it is, the learner makes no update and lets
        the actor catch up (Python runs one thread's code at a time), so the robot keeps its pace and the updates
        per step fall instead, but never below ``min_share`` of ``updates_per_step`` (a machine too slow for the
        pace still learns). ``None``: the learner never gives way.
    :param min_share: the share of the asked updates per step the learner keeps while giving way, in [0, 1]
    :param hold: what to keep when the learner falls behind: ``"pace"`` (the default, as above: the robot keeps its
        pace, the updates per step fall) or ``"updates"`` (after each step the acting thread waits until the learner
        has made every update owed so far, less one, and the learner never gives way: the robot slows); or a function
        that says which, read at every step (a :class:`~sb3_cair.human.FeedbackSource`'s ``hold``, which the page
        sets)
    """

    def __init__(
        self,
        model: OffPolicyAlgorithm,
        updates_per_step: float | None = None,
        publish_every: float = 0.05,
        actor_late: Callable[[], bool] | None = None,
        min_share: float = 0.1,
        hold: str | Callable[[], str] = "pace",
    ):
        if not isinstance(model, OffPolicyAlgorithm):
            raise ValueError(
                f"ConcurrentLearner trains off-policy models (a replay buffer the learner samples while the actor "
                f"writes): got {type(model).__name__}."
            )
        if updates_per_step is None:
            updates_per_step = default_updates_per_step(model)
        if isinstance(updates_per_step, bool) or not isinstance(updates_per_step, (int, float)) or not updates_per_step > 0:
            raise ValueError(f"updates_per_step must be a positive number, got {updates_per_step!r}.")
        if isinstance(publish_every, bool) or not isinstance(publish_every, (int, float)) or not publish_every >= 0:
            raise ValueError(f"publish_every must be a non-negative number of seconds, got {publish_every!r}.")
        self.model, self.updates_per_step, self.publish_every = model, float(updates_per_step), float(publish_every)
        if isinstance(min_share, bool) or not isinstance(min_share, (int, float)) or not 0.0 <= min_share <= 1.0:
            raise ValueError(f"min_share must be a share in [0, 1] of the asked updates per step, got {min_share!r}.")
        self.actor_late, self.min_share = actor_late, float(min_share)
        if not callable(hold) and hold not in HOLDS:
            raise ValueError(f"hold must be one of {HOLDS} or a function that says which, got {hold!r}.")
        self.hold = hold
        self.held_for_updates = 0.0  # seconds the acting thread waited for the learner (hold="updates")
        self._settings: tuple[int, Any] | None = None  # the model's gradient_steps and train_freq outside learn
        self._updated = threading.Event()
        self.gave_way = 0  # times the learner waited for a late actor
        self.acting_policy: Any = None
        self.publications = 0
        self._publish_lock = threading.Lock()
        self._published_at = 0.0
        self.updates = 0
        self.error: BaseException | None = None
        self.learner_seconds = 0.0  # time spent in updates
        self._log_lock = threading.Lock()
        self._train_lock = threading.Lock()  # the learner's updates, and a per-step hook that changes the networks
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._counted_from: int | None = None
        self._locked_logger: Any = None

    def _lock_logger(self, logger: Any) -> None:
        def locked(method: Any) -> Any:
            def call(*args: Any, **kwargs: Any) -> Any:
                with self._log_lock:
                    return method(*args, **kwargs)

            return call

        for name in LOGGER_METHODS:
            setattr(logger, name, locked(getattr(logger, name)))
        self._locked_logger = logger

    def learn(self, total_timesteps: int, callback: Any = None, **kwargs: Any) -> OffPolicyAlgorithm:
        """``model.learn(total_timesteps, callback, **kwargs)`` with the updates in the learner thread."""
        model = self.model
        gradient_steps, train_freq = model.gradient_steps, model.train_freq
        self._settings = (gradient_steps, train_freq)  # (as_saved puts them back for a checkpoint)
        model.gradient_steps = 0  # SB3's loop collects and makes no update itself
        # ... one step at a time, so that it stops at total_timesteps (a train_freq of 64 would collect to 3,520 of 3,500)
        model.train_freq = TrainFreq(1, TrainFrequencyUnit.STEP)  # type: ignore[assignment]
        self.acting_policy = copy.deepcopy(model.policy)
        # the model's own predict, on the acting copy
        model.predict = self._predict  # type: ignore[method-assign]
        if type(model)._on_step is not OffPolicyAlgorithm._on_step:  # a per-step hook that changes the networks
            on_step = model._on_step

            def locked_on_step() -> None:
                with self._train_lock:
                    on_step()

            model._on_step = locked_on_step  # type: ignore[method-assign]
        learner = threading.Thread(target=self._learn, name="sb3-cair-learner", daemon=True)
        self._stop.clear()
        self._counted_from = None
        watch = _Watch(self)
        if callback is None:
            callbacks: list[BaseCallback] = []
        elif isinstance(callback, list):
            callbacks = list(callback)
        else:
            callbacks = [callback if isinstance(callback, BaseCallback) else ConvertCallback(callback)]
        learner.start()
        try:
            model.learn(total_timesteps, callback=CallbackList([*callbacks, watch]), **kwargs)
        finally:
            self._stop.set()
            self._wake.set()
            learner.join()
            model.gradient_steps, model.train_freq = gradient_steps, train_freq
            model.__dict__.pop("predict", None)  # the class's predict again (and nothing of this in a saved model)
            model.__dict__.pop("_on_step", None)
            if self._locked_logger is not None:
                for name in LOGGER_METHODS:
                    self._locked_logger.__dict__.pop(name, None)  # the logger's own methods again
        if self.error is not None:
            raise RuntimeError(f"the learner thread failed: {self.error!r}") from self.error
        return model

    @contextlib.contextmanager
    def as_saved(self) -> Iterator[OffPolicyAlgorithm]:
        """
        Within this context the learner makes no update and the model has its own settings and methods again (as
        :meth:`learn` found them), so that ``model.save`` and ``save_replay_buffer`` write what they write outside a
        concurrent run: for a checkpoint taken from one of ``learn``'s callbacks (in the acting thread).
        """
        model = self.model
        with self._train_lock:
            patched: dict[str, Any] = {n: model.__dict__.pop(n) for n in ("predict", "_on_step") if n in model.__dict__}
            during = model.gradient_steps, model.train_freq
            if self._settings is not None:
                model.gradient_steps, model.train_freq = self._settings
            try:
                yield model
            finally:
                model.gradient_steps, model.train_freq = during
                model.__dict__.update(patched)

    def _predict(self, *args: Any, **kwargs: Any) -> Any:
        """The model's class's ``predict`` (epsilon-greedy for DQN, ...) on a view whose policy is the acting copy."""
        model = self.model
        with self._publish_lock:
            result = type(model).predict(_ActingView(model, self.acting_policy), *args, **kwargs)  # type: ignore[arg-type]
            trust = getattr(self.acting_policy, "last_trust", None)
        if trust is not None:  # CAIR's rollout statistics read it from the model's policy
            model.policy.last_trust = trust
        return result

    def _publish(self) -> None:
        with self._publish_lock:
            self.acting_policy.load_state_dict(self.model.policy.state_dict())
        self._published_at = time.perf_counter()
        self.publications += 1

    # ------------------------------------------------------------------ the learner's side

    def _owed(self, share: float = 1.0, slack: float = 0.0) -> bool:
        """Whether fewer updates were made than ``share`` of those asked for the steps since learning started, less
        ``slack`` updates."""
        start = self._counted_from
        asked = share * self.updates_per_step * (self.model.num_timesteps - start) if start is not None else 0.0
        return start is not None and self.updates < asked - slack

    def _holding_updates(self) -> bool:
        return (self.hold() if callable(self.hold) else self.hold) == "updates"

    def _wait_for_updates(self) -> None:
        """With ``hold="updates"``, the acting thread waits (after its step) until at most one owed update is left."""
        if not self._holding_updates():
            return
        started = time.perf_counter()
        while self._owed(slack=1.0) and not self._stop.is_set() and self.error is None:
            self._updated.wait(timeout=0.05)
            self._updated.clear()
        self.held_for_updates += time.perf_counter() - started

    def _learn(self) -> None:
        model = self.model
        try:
            while not self._stop.is_set():
                if not self._owed():
                    self._wake.wait(timeout=0.05)
                    self._wake.clear()
                    continue
                giving_way = self.actor_late is not None and not self._holding_updates() and self.actor_late()
                if giving_way and not self._owed(self.min_share):
                    self.gave_way += 1
                    self._wake.wait(timeout=0.02)  # until the actor's next step (or a little while)
                    self._wake.clear()
                    continue
                started = time.perf_counter()
                with self._train_lock:
                    model.train(gradient_steps=1, batch_size=model.batch_size)
                self.learner_seconds += time.perf_counter() - started
                self.updates += 1
                self._updated.set()
                if time.perf_counter() - self._published_at >= self.publish_every:
                    self._publish()
        except BaseException as error:  # reported to the acting thread, which stops and raises it
            self.error = error

    def stats(self) -> dict[str, Any]:
        """Updates made, steps since learning started, the achieved and asked updates per step, seconds per update."""
        start = self._counted_from if self._counted_from is not None else self.model.learning_starts
        steps = max(0, self.model.num_timesteps - start)
        return {
            "updates": self.updates,
            "steps_learning": steps,
            "updates_per_step": self.updates / steps if steps else None,
            "updates_per_step_asked": self.updates_per_step,
            "seconds_per_update": self.learner_seconds / self.updates if self.updates else None,
            "publications": self.publications,
            "gave_way": self.gave_way,
            "held_for_updates_seconds": self.held_for_updates,
        }
