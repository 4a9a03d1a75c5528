"""
A scripted person in a live session, in simulated time: what a person deciding whether to teach wants to know is
how many minutes of their time the robot needs, and a person cannot be asked to sit through every setting.

:class:`SimulatedPerson` sits between the task and :class:`~sb3_cair.human.HumanTeacher`, which runs the session
exactly as it does for a person (pace, frames published, the credit window, toggle mode, the session record). The
person watches the frames the page shows (each seen ``frame_latency`` after it is published, the page's measured
median), judges the one on screen with a rule (a teacher of :mod:`sb3_cair.teachers` writing its judgement under
``judgement_key``), gets ``error_rate`` of its judgements wrong, decides at most ``max_rate`` times a second, and acts
``reaction`` seconds (drawn uniformly) after seeing the frame. It uses toggle mode as a person would: once its
judgements have agreed for ``hold_after`` seconds it holds that value (every step then carries it), switches the held
value when its judgement changes, and goes back to single presses when the held value flipped twice within
``unsteady`` seconds.

Time is a :class:`PersonClock`: the session's clock (``FeedbackSource(clock=...)``) and the pacing's sleep
(``HumanTeacher(sleep=...)``), which delivers the person's presses due meanwhile, each at its own time. The steps
then keep the pace exactly, as a live session does where the machine keeps it (RESULTS.md section 13 measures where
it does), and the learner's updates take no simulated time: ``minutes`` is steps over pace.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.human.source import FeedbackSource

#: The page's measured median time from a frame's publication to its display (benchmarks/results/teach_pace_*.json)
FRAME_LATENCY = 0.02


class PersonClock:
    """Simulated seconds: ``clock()`` for a :class:`FeedbackSource`, :meth:`sleep` for the pacing; sleeping runs
    the actions scheduled with :meth:`at` that fall due meanwhile, each with the clock at its time."""

    def __init__(self, start: float = 0.0) -> None:
        self.t = float(start)
        self._due: list[tuple[float, int, Callable[[], None]]] = []
        self._order = itertools.count()

    def __call__(self) -> float:
        return self.t

    def at(self, when: float, action: Callable[[], None]) -> None:
        heapq.heappush(self._due, (float(when), next(self._order), action))

    def sleep(self, seconds: float) -> None:
        end = self.t + max(float(seconds), 0.0)
        while self._due and self._due[0][0] <= end:
            when, _, action = heapq.heappop(self._due)
            self.t = max(self.t, when)
            action()
        self.t = end


class SimulatedPerson(gym.Wrapper):
    """
    A scripted person watching ``env`` through a :class:`~sb3_cair.human.HumanTeacher` (see the module docstring).

    :param env: the task wrapped by the rule the person judges with (a teacher writing ``info[judgement_key]``)
    :param source: the session's feedback source (its clock a ``clock``)
    :param clock: the session's simulated time
    :param reaction: the reaction delay's range, seconds (drawn uniformly per decision)
    :param error_rate: the share of judgements the person gets wrong (their sign flipped)
    :param max_rate: decisions (and so presses) per second at most
    :param hold_after: seconds of agreeing judgements after which the person holds the value (toggle mode);
        ``None``: never toggles
    :param unsteady: the held value flipping twice within this many seconds sends the person back to presses
    :param frame_latency: seconds from a frame's publication to the person seeing it
    :param judgement_key: the ``info`` key of the rule's judgement (taken out of ``info``)
    :param seed: seeds the person's draws (reaction delays, errors)
    """

    def __init__(
        self,
        env: gym.Env,
        source: FeedbackSource,
        clock: PersonClock,
        reaction: tuple[float, float] = (0.3, 0.8),
        error_rate: float = 0.1,
        max_rate: float = 3.0,
        hold_after: float | None = 1.0,
        unsteady: float = 2.0,
        frame_latency: float = FRAME_LATENCY,
        judgement_key: str = "judgement",
        seed: int | None = None,
    ) -> None:
        super().__init__(env)
        lo, hi = reaction
        if not 0.0 <= lo <= hi:
            raise ValueError(f"reaction must be (lo, hi) seconds with 0 <= lo <= hi, got {reaction!r}.")
        if not 0.0 <= error_rate <= 1.0:
            raise ValueError(f"error_rate must be in [0, 1], got {error_rate!r}.")
        if not max_rate > 0.0:
            raise ValueError(f"max_rate must be a positive number of decisions per second, got {max_rate!r}.")
        if source.clock is not clock:
            raise ValueError("the source must run on the person's clock: FeedbackSource(clock=clock).")
        self.source, self.clock = source, clock
        self.reaction, self.error_rate, self.max_rate = (float(lo), float(hi)), float(error_rate), float(max_rate)
        self.hold_after, self.unsteady, self.frame_latency = hold_after, float(unsteady), float(frame_latency)
        self.judgement_key = judgement_key
        self.rng = np.random.default_rng(seed)
        self._judgements: dict[int, int] = {}  # frame sequence number -> the rule's judgement of what it shows
        self._frames = -1  # the sequence number of the last frame published (the source numbers them from 0)
        self._last_decision = -np.inf
        self._streak_value, self._streak_since = 0, 0.0  # the decision the recent ones agree on, since when
        self._flips: deque[float] = deque(maxlen=2)  # when the held value last changed
        self.presses = 0
        #: decisions by the rule's judgement and the person's: (rule, person) -> count, e.g. (-1, 1) a wrong "good"
        self.judged: dict[tuple[int, int], int] = {(1, 1): 0, (1, -1): 0, (-1, 1): 0, (-1, -1): 0}

    @property
    def render_mode(self) -> str | None:  # type: ignore[override]
        return "rgb_array"  # the page "shows" frames; the person reads what they show from the rule

    def render(self) -> Any:
        return np.zeros((1, 1, 3), np.uint8)  # nobody looks at the pixels: no rendering cost

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        info.pop(self.judgement_key, None)
        self._frames += 1  # the reset's frame (it shows no transition: the person does not judge it)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        self._watch()  # the frame of the last transition is on the page now
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._frames += 1
        if self.judgement_key not in info:
            raise ValueError(f"SimulatedPerson judges with a rule that writes info[{self.judgement_key!r}]: wrap the task "
                             f"with a teacher made with key={self.judgement_key!r}.")  # fmt: skip
        self._judgements[self._frames] = int(info.pop(self.judgement_key))
        return obs, reward, terminated, truncated, info

    def _watch(self) -> None:
        frame = self.source.latest()
        now = self.clock()
        if frame is None or frame.seq not in self._judgements:
            return
        for seq in [s for s in self._judgements if s < frame.seq]:
            del self._judgements[seq]  # frames no longer on screen
        seen = max(now, frame.published_at + self.frame_latency)
        if seen - self._last_decision < 1.0 / self.max_rate:
            return
        self._last_decision = seen
        value = self._judgements[frame.seq]
        if value == 0:
            return
        rule = value = 1 if value > 0 else -1
        if self.rng.random() < self.error_rate:
            value = -value
        self.judged[rule, value] += 1
        self.clock.at(seen + self.rng.uniform(*self.reaction), self._act(seen, value))

    def _act(self, seen: float, value: int) -> Callable[[], None]:
        def act() -> None:
            if not self.source.teaching:
                return
            self.presses += 1
            if self.source.mode == "toggle":
                if value != self.source.held:
                    self._flips.append(self.clock())
                    if len(self._flips) == 2 and self._flips[1] - self._flips[0] < self.unsteady:
                        self.source.set_mode("press")  # too unsteady to hold: single presses again
                        self.source.press(value)
                        return
                    self.source.toggle(value)
                return
            self.source.press(value)
            if value != self._streak_value:  # a new streak of agreeing judgements starts
                self._streak_value, self._streak_since = value, seen
            elif self.hold_after is not None and seen - self._streak_since >= self.hold_after:
                self.source.set_mode("toggle")  # steady: hold it
                self.source.toggle(value)
                self._flips.clear()
                self._streak_value = 0

        return act

    def stats(self) -> dict[str, Any]:
        """Counts of decisions, presses and errors, and the decisions by sign: ``good`` / ``bad`` the person's,
        ``good_right`` the "good"s the rule agrees with, ``good_wrong`` those it does not (a wrong "good" is the
        noise that buries a rule's rare approvals)."""
        j = self.judged
        return {
            "decisions": sum(j.values()),
            "presses": self.presses,
            "errors": j[1, -1] + j[-1, 1],
            "good": j[1, 1] + j[-1, 1],
            "bad": j[1, -1] + j[-1, -1],
            "good_right": j[1, 1],
            "good_wrong": j[-1, 1],
        }
