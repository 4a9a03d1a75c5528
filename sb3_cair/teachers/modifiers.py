"""
Imperfect teachers: wrappers that change what an inner teacher said (they never touch observation, reward or
termination). Each composes with every other and with every teacher, and draws its randomness from its own
generator, seeded from ``reset(seed=...)``, so runs are reproducible and the environment's own random stream
is left alone.
"""

from __future__ import annotations

import abc
from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.common.credit import DEEP_TAMER_WINDOW, steps_in_window
from sb3_cair.common.feedback import FEEDBACK_KEY, steps_ago_key, weights_key
from sb3_cair.teachers.base import Teacher


def _check_probability(name: str, value: Any) -> float:
    try:
        p = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}.") from None
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}.")
    return p


def _check_count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}.")
    return int(value)


def _has_teacher(env: gym.Env, key: str) -> bool:
    """Whether a teacher writing ``key`` sits somewhere inside ``env``."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, (Teacher, FeedbackModifier)) and env.key == key:
            return True
        env = env.env
    return False


class FeedbackModifier(gym.Wrapper, gym.utils.RecordConstructorArgs, abc.ABC):
    """
    Base of the modifiers: after each step, :meth:`modify` turns the inner teacher's ``info[key]`` into what the
    learner hears. Its generator ``self.rng`` is reseeded by ``reset(seed=...)``.

    :param env: an environment wrapped with a teacher that writes ``key``
    :param key: the ``info`` key to modify
    """

    def __init__(self, env: gym.Env, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, key=key)
        gym.Wrapper.__init__(self, env)
        if not _has_teacher(env, key):
            raise ValueError(
                f"{type(self).__name__} modifies the feedback a teacher writes under {key!r}, but none is inside {env}: "
                f"wrap a teacher first, e.g. {type(self).__name__}(SeeableTeacher(gym.make('BipedalWalker-v3')), ...)."
            )
        self.key = key
        self.rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            # A stream of its own, derived from the seed (the environment's np_random is left alone).
            self.rng = np.random.default_rng([seed, sum(map(ord, type(self).__name__))])
        self.on_reset(seeded=seed is not None)
        return self.env.reset(seed=seed, options=options)

    def on_reset(self, seeded: bool) -> None:
        """
        Called at every reset, before the inner reset: episode-level state goes here.

        :param seeded: whether the reset was given a seed (a fresh, reproducible start, not an auto-reset)
        """

    @abc.abstractmethod
    def modify(self, value: int, info: dict[str, Any]) -> int:
        """What the learner hears when the inner teacher said ``value`` (may also edit ``info``)."""

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info[self.key] = self.modify(int(info[self.key]), info)
        return obs, reward, terminated, truncated, info


class NoisyFeedback(FeedbackModifier):
    """
    Flips the sign of each feedback with probability ``flip_prob`` (an inconsistent teacher: the consistency
    ``C`` of Policy Shaping is ``1 - flip_prob``). Silence stays silence.

    :param env: an environment wrapped with a teacher
    :param flip_prob: probability of flipping each +1 / -1
    :param key: the ``info`` key to modify
    """

    def __init__(self, env: gym.Env, flip_prob: float = 0.1, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, flip_prob=flip_prob, key=key)
        self.flip_prob = _check_probability("flip_prob", flip_prob)
        super().__init__(env, key=key)

    def modify(self, value: int, info: dict[str, Any]) -> int:
        return -value if value != 0 and self.rng.random() < self.flip_prob else value


class SparseFeedback(FeedbackModifier):
    """
    The teacher speaks on only some steps, silent (0) on the others: on each step with probability ``prob``,
    and/or only on every ``every``-th step of an episode (steps 1, 2, ... from the reset). With both, it speaks
    on every ``every``-th step with probability ``prob``.

    :param env: an environment wrapped with a teacher
    :param prob: probability of speaking on a step (``None``: always, subject to ``every``)
    :param every: speak only on steps ``every``, ``2 every``, ... of each episode (``None``: any step)
    :param key: the ``info`` key to modify
    """

    def __init__(self, env: gym.Env, prob: float | None = None, every: int | None = None, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, prob=prob, every=every, key=key)
        if prob is None and every is None:
            raise ValueError("SparseFeedback needs prob= (probability of speaking) and/or every= (speak every k-th step).")
        self.prob = None if prob is None else _check_probability("prob", prob)
        self.every = None if every is None else _check_count("every", every, 1)
        super().__init__(env, key=key)
        self.t = 0

    def on_reset(self, seeded: bool) -> None:
        self.t = 0

    def modify(self, value: int, info: dict[str, Any]) -> int:
        self.t += 1
        if self.every is not None and self.t % self.every != 0:
            return 0
        if self.prob is not None and self.rng.random() >= self.prob:
            return 0
        return value


class DelayedFeedback(FeedbackModifier):
    """
    Feedback about step ``t`` arrives at step ``t + steps``, and says so: ``info["feedback_steps_ago"]`` holds
    the delay (added to any the inner teacher reported), so CAIR stores it against the transition it is about
    (see :mod:`sb3_cair.common.feedback`). The delay runs on across episode resets: feedback about the last
    steps of an episode arrives early in the next one, still credited to the right transition. The first
    ``steps`` steps of the stream are silent; a reset with a seed starts a new stream (pending feedback is
    dropped), so seeded runs reproduce.

    :param env: an environment wrapped with a teacher
    :param steps: the delay in steps (0: no delay)
    :param key: the ``info`` key to modify
    """

    def __init__(self, env: gym.Env, steps: int = 1, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, steps=steps, key=key)
        self.steps = _check_count("steps", steps, 0)
        super().__init__(env, key=key)
        self._pending: deque[tuple[int, tuple[int, ...]]] = deque()

    def on_reset(self, seeded: bool) -> None:
        if seeded:  # a fresh start: what was on its way belongs to the old stream
            self._pending.clear()

    def modify(self, value: int, info: dict[str, Any]) -> int:
        offsets_key = steps_ago_key(self.key)
        inner = info.get(offsets_key, 0)
        inner_offsets = tuple(int(o) for o in np.atleast_1d(inner))
        self._pending.append((value, inner_offsets))
        if len(self._pending) <= self.steps:
            info.pop(offsets_key, None)
            return 0
        delayed_value, delayed_offsets = self._pending.popleft()
        offsets = tuple(o + self.steps for o in delayed_offsets)
        info[offsets_key] = offsets[0] if len(offsets) == 1 else list(offsets)
        return delayed_value


class CreditWindow(FeedbackModifier):
    """
    Deep TAMER's credit assignment for a teacher at a fixed pace: each signal is credited to the transitions shown
    between ``window[1]`` and ``window[0]`` seconds before it, each weighted by its share of the uniform delay
    density over that window (:func:`sb3_cair.common.credit.steps_in_window`), through ``info["feedback_steps_ago"]``
    and ``info["feedback_weights"]``. What the inner teacher said about its offsets is replaced: the rule stands for
    a learner that does not know the teacher's exact reaction time. Compose it with
    :class:`DelayedFeedback` to simulate a teacher who reacts late, e.g.
    ``CreditWindow(DelayedFeedback(teacher, steps=5), step_seconds=0.1)``.

    Offsets before the first step of the stream (since the last seeded reset) are left out; a signal with none
    left is dropped (silence). Deep TAMER's 0.2-4 s at 0.1 s a step credits offsets 2 to 39, 1/38 each; the learner's
    ``feedback_horizon`` must reach the oldest offset.

    :param env: an environment wrapped with a teacher
    :param step_seconds: how long each step is shown to the teacher (0.1: 10 steps a second)
    :param window: (lo, hi), the shortest and longest reaction delay credited, in seconds
    :param key: the ``info`` key to modify
    """

    def __init__(
        self,
        env: gym.Env,
        step_seconds: float = 0.1,
        window: tuple[float, float] = DEEP_TAMER_WINDOW,
        key: str = FEEDBACK_KEY,
    ):
        gym.utils.RecordConstructorArgs.__init__(self, step_seconds=step_seconds, window=tuple(window), key=key)
        self.offsets, weights = steps_in_window(step_seconds, window)
        self.weights = tuple(float(w) for w in weights)
        self.step_seconds, self.window = float(step_seconds), (float(window[0]), float(window[1]))
        super().__init__(env, key=key)
        self.t = 0

    def on_reset(self, seeded: bool) -> None:
        if seeded:  # a new stream: nothing before it can be credited
            self.t = 0

    def modify(self, value: int, info: dict[str, Any]) -> int:
        self.t += 1
        offsets_key, w_key = steps_ago_key(self.key), weights_key(self.key)
        info.pop(offsets_key, None)
        info.pop(w_key, None)
        if value == 0:
            return 0
        kept = [(d, w) for d, w in zip(self.offsets, self.weights, strict=True) if d < self.t]
        if not kept:
            return 0
        info[offsets_key] = [d for d, _ in kept]
        info[w_key] = [w for _, w in kept]
        return value


class ToggleFeedback(FeedbackModifier):
    """
    The paper's toggle mode, simulated: the teacher presses a key only when its opinion changes, and the value
    it pressed holds on every later step until the next press or the end of the episode. Its opinion is what
    the inner teacher says (silence keeps the previous opinion); a press lands ``reaction_steps`` steps after the
    opinion changed (a person's reaction time), and is dropped if the opinion changed back meanwhile. Before
    the first press of an episode the learner hears 0.

    :param env: an environment wrapped with a teacher
    :param reaction_steps: steps between a change of opinion and the press
    :param key: the ``info`` key to modify
    """

    def __init__(self, env: gym.Env, reaction_steps: int = 0, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, reaction_steps=reaction_steps, key=key)
        self.reaction_steps = _check_count("reaction_steps", reaction_steps, 0)
        super().__init__(env, key=key)
        self.on_reset(seeded=True)

    def on_reset(self, seeded: bool) -> None:
        self.held = 0
        self.opinion = 0
        self.press: tuple[int, int] | None = None  # (step it lands on, value)
        self.t = 0

    def _land(self) -> None:
        if self.press is not None and self.t >= self.press[0]:
            self.held, self.press = self.press[1], None

    def modify(self, value: int, info: dict[str, Any]) -> int:
        self.t += 1
        self._land()  # a press decided earlier lands before this step's change of opinion
        if value != 0 and value != self.opinion:
            self.opinion = value
            self.press = (self.t + self.reaction_steps, value) if value != self.held else None
        self._land()  # with no reaction time, the press lands at once
        return self.held


class FeedbackBudget(FeedbackModifier):
    """
    The teacher stops after ``max_feedback`` signals (+1 or -1) in total, across episodes: a teacher who
    disengages. Afterwards the learner hears only silence. ``remaining`` tells how many are left.

    :param env: an environment wrapped with a teacher
    :param max_feedback: the number of signals the teacher gives
    :param key: the ``info`` key to modify
    """

    def __init__(self, env: gym.Env, max_feedback: int = 1000, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(self, max_feedback=max_feedback, key=key)
        self.max_feedback = _check_count("max_feedback", max_feedback, 0)
        super().__init__(env, key=key)
        self.remaining = self.max_feedback

    def modify(self, value: int, info: dict[str, Any]) -> int:
        if value == 0 or self.remaining == 0:
            return 0
        self.remaining -= 1
        return value
