"""
The meeting point of a person and the learner: a thread-safe :class:`FeedbackSource` that a page's server (or any
other input) writes to and :class:`~sb3_cair.human.teacher.HumanTeacher` reads from, without either waiting for
the other.

It holds the person's presses (each time-stamped on arrival with the source's clock), the toggle state (the value
held until changed or cleared), the session's controls (pause, pace, mode, "stop teaching", each change logged as a
:class:`Control` for the session record), and what the page shows (the latest frame and the step, episode, return
and trust), and the session's episodes so far (:meth:`FeedbackSource.add_episode`: what the live view of the page
draws). A page's server waits on :meth:`FeedbackSource.wait_for_update` for the next frame or control change.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

MODES = ("press", "toggle")
#: The pace limits the controls accept (steps per second).
MIN_PACE, MAX_PACE = 0.5, 60.0
#: Presses waiting for a step at most (beyond it a press is refused: the robot is that far behind the person).
MAX_PENDING = 256


@dataclass(frozen=True)
class Press:
    """One signal from the person: ``value`` (+1 good, -1 bad; 0 clears a held toggle) at ``time`` (source clock)."""

    time: float
    value: int
    mode: str  # "press" or "toggle"
    client: str = ""


@dataclass(frozen=True)
class Control:
    """A change of the session's controls at ``time`` (source clock): ``kind`` is ``"start"``, ``"pause"``,
    ``"resume"``, ``"pace"`` (``value``: steps per second), ``"hold"`` (``value``: ``"pace"`` or ``"updates"``),
    ``"mode"`` (``value``: the mode) or ``"stop_teaching"``."""

    time: float
    kind: str
    value: Any = None
    client: str = ""


@dataclass
class Frame:
    """The latest rendered frame (encoded, e.g. JPEG bytes), its sequence number and when it was published."""

    data: bytes
    seq: int
    published_at: float
    status: dict[str, Any] = field(default_factory=dict)


def check_value(value: Any, allow_clear: bool) -> int:
    """A feedback value from outside: +1 or -1 (or 0 when it clears a toggle); anything else is a ValueError."""
    allowed = (-1, 0, 1) if allow_clear else (-1, 1)
    if isinstance(value, bool) or not isinstance(value, int) or value not in allowed:
        raise ValueError(f"feedback value must be one of {allowed}, got {value!r}")
    return value


#: What a session keeps when learning cannot keep up with the robot: its pace (fewer updates per step) or the updates
#: per step (the robot slows); see :class:`~sb3_cair.human.concurrent.ConcurrentLearner`
HOLDS = ("pace", "updates")


def check_hold(hold: Any) -> str:
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS} (keep the pace, or keep the updates per step), got {hold!r}")
    return str(hold)


def check_pace(steps_per_second: Any) -> float:
    """A pace in steps per second, within [MIN_PACE, MAX_PACE]."""
    if isinstance(steps_per_second, bool) or not isinstance(steps_per_second, (int, float)):
        raise ValueError(f"steps_per_second must be a number, got {steps_per_second!r}")
    if not MIN_PACE <= float(steps_per_second) <= MAX_PACE:
        raise ValueError(f"steps_per_second must be between {MIN_PACE} and {MAX_PACE}, got {steps_per_second!r}")
    return float(steps_per_second)


class FeedbackSource:
    """
    Thread-safe inbox of a person's feedback and the controls of a teaching session.

    :param steps_per_second: the pace the environment steps at (adjustable while running, :meth:`set_pace`)
    :param clock: the clock presses and frames are stamped with (``time.monotonic``; tests give their own)
    :param max_pending: presses waiting for a step at most; a press beyond it is refused (ValueError)
    :param wait_for_start: the session waits, paused, until the person starts it (:meth:`start`, the page's start);
        False: it runs from the start
    :param hold: when learning falls behind, ``"pace"`` keeps the robot's pace (fewer updates per step) and
        ``"updates"`` keeps the updates per step (the robot slows); adjustable while running (:meth:`set_hold`)
    """

    def __init__(
        self,
        steps_per_second: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
        max_pending: int = MAX_PENDING,
        wait_for_start: bool = False,
        hold: str = "pace",
    ):
        if isinstance(max_pending, bool) or not isinstance(max_pending, int) or max_pending < 1:
            raise ValueError(f"max_pending must be a positive integer, got {max_pending!r}")
        self.clock = clock
        self.max_pending = max_pending
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)  # notified on every new frame and control change
        self._controls_version = 0
        self._events: list[Control] = []  # every control change, for the session record (taken with take_events)
        self._presses: deque[Press] = deque()
        self._held = 0
        self._mode = "press"
        self._pace = check_pace(steps_per_second)
        self._hold = check_hold(hold)
        self._teaching = True
        self._unpaused = threading.Event()
        self._started = not wait_for_start
        if self._started:
            self._unpaused.set()
        self._closed = False
        self._frame: Frame | None = None
        self._log: list[Press] = []  # every signal, for the session record (taken with take_log)
        self._signals = 0  # every signal taken since the session began (all pages; the pages show it)
        self._episodes: list[dict[str, Any]] = []  # one record per finished episode (the page's live view)
        self.frame_latencies: deque[float] = deque(maxlen=10_000)  # seconds from publish to shown on a page

    # ------------------------------------------------------------------ the person's side

    def press(self, value: int, client: str = "") -> Press:
        """A press (+1 / -1) now. In toggle mode it sets the held value instead (see :meth:`toggle`)."""
        if self.mode == "toggle":
            return self.toggle(value, client)
        value = check_value(value, allow_clear=False)
        with self._lock:
            press = Press(self.clock(), value, "press", client)
            if self._teaching:
                if len(self._presses) >= self.max_pending:
                    raise ValueError(
                        f"{len(self._presses)} presses are waiting for the robot's next steps: wait for it to catch up"
                    )
                self._presses.append(press)
                self._log.append(press)
                self._signals += 1
                self._controls_changed()
        return press

    def toggle(self, value: int, client: str = "") -> Press:
        """Hold ``value`` (+1 / -1) from now on every step, or clear it (0)."""
        value = check_value(value, allow_clear=True)
        with self._lock:
            press = Press(self.clock(), value, "toggle", client)
            if self._teaching:
                self._held = value
                self._log.append(press)
                self._signals += 1
                self._controls_changed()
        return press

    def _controls_changed(self) -> None:
        """Count a change of what the pages show as the controls, and wake their senders (the caller holds the lock)."""
        self._controls_version += 1
        self._changed.notify_all()

    def _control(self, kind: str, value: Any = None, client: str = "") -> None:
        """Log a control change for the session record, and tell the pages (the caller holds the lock)."""
        self._events.append(Control(self.clock(), kind, value, client))
        self._controls_changed()

    def set_mode(self, mode: str, client: str = "") -> None:
        """``"press"`` (one signal per key press) or ``"toggle"`` (the last value is held); switching clears the held value."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        with self._lock:
            if mode != self._mode:
                self._mode = mode
                if self._held != 0:
                    self._held = 0
                    self._log.append(Press(self.clock(), 0, "toggle", client))
                self._control("mode", mode, client)

    def set_pace(self, steps_per_second: float, client: str = "") -> None:
        self._set_control("pace", "_pace", check_pace(steps_per_second), client)

    def _set_control(self, kind: str, attribute: str, value: Any, client: str) -> None:
        """Set a control (a checked ``value``) and log its change, if it changes."""
        with self._lock:
            if value != getattr(self, attribute):
                setattr(self, attribute, value)
                self._control(kind, value, client)

    def set_hold(self, hold: str, client: str = "") -> None:
        """What to keep when learning falls behind: ``"pace"`` or ``"updates"`` (see the constructor)."""
        self._set_control("hold", "_hold", check_hold(hold), client)

    @property
    def hold(self) -> str:
        return self._hold

    def start(self, client: str = "") -> None:
        """The person starts the session (it waited for them since ``wait_for_start``); nothing if it has started."""
        with self._lock:
            if not self._started:
                self._started = True
                self._unpaused.set()
                self._control("start", None, client)

    def pause(self, client: str = "") -> None:
        with self._lock:
            if not self._started:
                return  # (before the start the session is held anyway)
            if self._unpaused.is_set():
                self._unpaused.clear()
                self._control("pause", None, client)

    def resume(self, client: str = "") -> None:
        with self._lock:
            if not self._started and not self._closed:
                return  # (only start() begins the session)
            if not self._unpaused.is_set():
                self._unpaused.set()
                self._control("resume", None, client)

    def stop_teaching(self, client: str = "") -> None:
        """The person stops: from now on the learner hears silence and trains on the reward alone."""
        with self._lock:
            if self._teaching:
                self._teaching = False
                self._presses.clear()
                self._held = 0
                self._control("stop_teaching", None, client)
        self.start(client)  # (a person who stops before starting lets the robot go on without them)
        self.resume(client)

    def close(self) -> None:
        """The session ends: nothing blocks on the source any more."""
        with self._lock:
            self._closed = True
            self._controls_changed()
        self.resume("server: session ended")

    # ------------------------------------------------------------------ the learner's side

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def held(self) -> int:
        """The value held in toggle mode (0: none)."""
        return self._held

    @property
    def pace(self) -> float:
        return self._pace

    @property
    def teaching(self) -> bool:
        return self._teaching

    @property
    def paused(self) -> bool:
        return not self._unpaused.is_set()

    @property
    def started(self) -> bool:
        """Whether the session has started (always, without ``wait_for_start``)."""
        return self._started

    @property
    def closed(self) -> bool:
        return self._closed

    def wait_while_paused(self) -> bool:
        """Block while the session is paused (returns at once otherwise, or once closed); returns whether it waited."""
        waited = False
        while not self._unpaused.wait(timeout=0.2):
            waited = True
            if self._closed:
                break
        return waited

    def take_presses(self) -> list[Press]:
        """The presses that arrived since the last call, oldest first."""
        with self._lock:
            presses = list(self._presses)
            self._presses.clear()
        return presses

    def take_log(self) -> list[Press]:
        """Every signal (presses, toggles, clears) since the last call, for the session record."""
        with self._lock:
            log, self._log = self._log, []
        return log

    def take_events(self) -> list[Control]:
        """Every control change (pause, resume, pace, mode, stop teaching) since the last call, for the session record."""
        with self._lock:
            events, self._events = self._events, []
        return events

    # ------------------------------------------------------------------ the page's side

    def publish(self, data: bytes, status: dict[str, Any]) -> Frame:
        """Make ``data`` (an encoded frame) and ``status`` the latest the page shows."""
        with self._lock:
            seq = self._frame.seq + 1 if self._frame is not None else 0
            self._frame = Frame(data, seq, self.clock(), dict(status))
            self._changed.notify_all()
            return self._frame

    def latest(self) -> Frame | None:
        return self._frame

    def add_episode(self, record: dict[str, Any]) -> None:
        """A finished episode's record (its end step, return, success, presses...: JSON values), for the pages."""
        with self._lock:
            self._episodes.append(dict(record))
            self._changed.notify_all()

    def episodes(self, since: int = 0) -> list[dict[str, Any]]:
        """The records of the episodes from index ``since`` on (all of them by default), oldest first."""
        with self._lock:
            return list(self._episodes[since:])

    @property
    def episode_count(self) -> int:
        return len(self._episodes)

    @property
    def controls_version(self) -> int:
        """A counter that changes with every control change (mode, held value, pause, pace, teaching, closing)."""
        return self._controls_version

    def wait_for_update(self, frame_seq: int, controls_version: int, timeout: float) -> bool:
        """
        Block until a frame newer than ``frame_seq`` is published, the controls differ from ``controls_version``,
        or ``timeout`` seconds pass. Returns whether something changed.
        """

        def changed() -> bool:
            frame = self._frame
            return self._controls_version != controls_version or (frame is not None and frame.seq != frame_seq)

        with self._changed:
            return self._changed.wait_for(changed, timeout=timeout)

    def frame_shown(self, seq: int) -> None:
        """A page reports that it displayed frame ``seq``: its latency is recorded (for the current frame only)."""
        frame = self._frame
        if frame is not None and frame.seq == seq:
            self.frame_latencies.append(self.clock() - frame.published_at)

    def controls(self) -> dict[str, Any]:
        """The state of the controls, for the page."""
        return {
            "mode": self._mode,
            "held": self._held,
            "steps_per_second": self._pace,
            "hold": self._hold,
            "paused": self.paused,
            "teaching": self._teaching,
            "signals": self._signals,
            "started": self._started,
        }
