"""
A person as a teacher: :class:`HumanTeacher` steps the environment in real time, shows every frame through a
:class:`~sb3_cair.human.source.FeedbackSource` (to a page, see :mod:`sb3_cair.human.server`), and turns the person's
presses into the feedback contract CAIR reads (:mod:`sb3_cair.common.feedback`).

Credit rule (:func:`sb3_cair.common.credit.window_weights`): a press at time ``t`` is about the transitions whose
frames were on screen between ``t - window[1]`` and ``t - window[0]`` (0.8 s and 0.1 s by default, the TAMER
literature's person window), each weighted by its share of that interval; they reach the learner as
``info["feedback_steps_ago"]`` and ``info["feedback_weights"]`` on the next step. The frame of transition ``k`` is
the one rendered after it (it shows what the action did), on screen until the next frame. One press is delivered a
step; presses that arrive faster wait for the following steps (their credit is computed from their own time, so
nothing is lost or moved). In toggle mode the held value is the feedback of every step while it is held (offset 0).
"""

from __future__ import annotations

import io
import time
from collections import deque
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.common.credit import check_window, window_weights
from sb3_cair.common.feedback import FEEDBACK_KEY, steps_ago_key, weights_key
from sb3_cair.human.source import FeedbackSource, Press

PERSON_WINDOW = (0.1, 0.8)
#: How far (in ticks of the pace) the steps may fall behind their clock and still catch up.
MAX_LAG_TICKS = 2
#: How late (in ticks) a step may start before the stepping counts as lagging (:attr:`HumanTeacher.lagging`).
LATE_TICKS = 0.25
#: A gap between two frames longer than this is recorded in :attr:`HumanTeacher.frame_gaps` (a visible freeze).
GAP_REPORTED = 0.25


def encode_jpeg(frame: np.ndarray, quality: int = 80) -> bytes:
    """An RGB array as JPEG bytes (Pillow)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


class HumanTeacher(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    A teacher whose feedback comes from a person through ``source`` (see the module docstring). The environment
    steps at the source's pace (``source.pace`` steps per second; slower if the learner takes longer), waits while
    the source is paused, and renders every step (``render_mode="rgb_array"``) for the page. The learner never
    waits for the person: silence is feedback 0.

    :param env: the environment, made with ``render_mode="rgb_array"``
    :param source: where the person's presses come from and where frames go
    :param window: (lo, hi) seconds: a press is about the frames shown between ``hi`` and ``lo`` seconds before it
    :param key: the ``info`` key to write
    :param recorder: a :class:`~sb3_cair.human.session.SessionRecorder` (or ``None``) that records every press and step
    :param status: a callable returning extra values for the page (e.g. CAIR's current trust)
    :param encode: turns a rendered frame into bytes for the page (JPEG by default)
    :param sleep: the pause function of the pacing (tests pass their own)
    """

    def __init__(
        self,
        env: gym.Env,
        source: FeedbackSource,
        window: tuple[float, float] = PERSON_WINDOW,
        key: str = FEEDBACK_KEY,
        recorder: Any = None,
        status: Callable[[], dict[str, Any]] | None = None,
        encode: Callable[[np.ndarray], bytes] = encode_jpeg,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if getattr(env, "render_mode", None) != "rgb_array":
            raise ValueError(
                "HumanTeacher shows every frame to the person: make the env with render_mode='rgb_array' "
                f"(e.g. gym.make('RobotPushMulti-v0', render_mode='rgb_array')), got render_mode={env.render_mode!r}."
            )
        if not isinstance(source, FeedbackSource):
            raise ValueError(f"source must be a FeedbackSource, got {source!r}.")
        gym.utils.RecordConstructorArgs.__init__(self, window=tuple(window), key=key, _disable_deepcopy=True)
        gym.Wrapper.__init__(self, env)
        self.source, self.key, self.recorder = source, key, recorder
        self.window = check_window(window)
        self.status_fn, self.encode, self.sleep = status, encode, sleep
        self.transitions = 0  # transitions so far (the index of the latest one; the first is 1)
        self.episode = 0
        self.episode_return = 0.0
        self.feedback_given = 0  # steps whose feedback was not silence
        self._shown: deque[tuple[float, int | None]] = deque()  # (time shown, transition index or None for a reset)
        self._pending: deque[Press] = deque()
        self._last_step_at: float | None = None
        self._next_step_at: float | None = None  # the tick the last step was due at
        self.lagging = False  # whether the last step started late (after its tick)
        self._step_times: deque[float] = deque(maxlen=50)
        # The pace the person saw: seconds between consecutive steps, pauses left out.
        self.paced_steps, self.paced_seconds = 0, 0.0
        self._last_frame_at: float | None = None
        self.frame_gaps: list[float] = []  # seconds between consecutive frames over GAP_REPORTED, pauses left out
        self._last_obs: Any = None
        self._last_info: dict[str, Any] = {}

    # ------------------------------------------------------------------ stepping

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        # (a session waiting for its start shows the first frame and waits at the first step)
        if self.source.started and self.source.wait_while_paused():
            self._paused_since_last_step()
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode += 1
        self.episode_return = 0.0
        self._last_obs, self._last_info = obs, info
        shown_at = self._show(None)
        if self.recorder is not None:
            self.recorder.reset(self.episode, shown_at)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self.source.wait_while_paused():
            self._paused_since_last_step()
        self._keep_pace()
        obs, reward, terminated, truncated, info = self.env.step(action)
        assert self.key not in info, f"info already has a {self.key!r} key: two teachers write the same key"
        self.transitions += 1
        self.episode_return += float(reward)
        value, offsets, weights, press = self._feedback()
        info[self.key] = value
        if value != 0:
            info[steps_ago_key(self.key)] = list(offsets)
            info[weights_key(self.key)] = list(weights)
            self.feedback_given += 1
        self._last_info = info
        shown_at = self._show(self.transitions)
        if self.recorder is not None:
            self.recorder.step(
                step=self.transitions,
                episode=self.episode,
                shown_at=shown_at,
                feedback=value,
                steps_ago=offsets,
                weights=weights,
                press=press,
                obs=self._last_obs,
                action=action,
                next_obs=obs,
                reward=float(reward),
                terminated=bool(terminated),
                truncated=bool(truncated),
            )
        self._record_signals()
        self._last_obs = obs
        return obs, reward, terminated, truncated, info

    def _record_signals(self) -> None:
        """The person's signals and the control changes since the last step, to the recorder (taken every step, so
        neither log grows without one)."""
        signals, events = self.source.take_log(), self.source.take_events()
        if self.recorder is not None:
            for signal in signals:
                self.recorder.press(signal, step=self.transitions, episode=self.episode)
            for event in events:
                self.recorder.control(event, step=self.transitions, episode=self.episode)

    def close(self) -> None:
        if self.recorder is None or not getattr(self.recorder, "closed", False):
            self._record_signals()  # what the person did after the last step (a pause, stop teaching) is kept too
        super().close()

    def _paused_since_last_step(self) -> None:
        """A pause is not slowness: the interval across it counts in no pace and no frame gap."""
        self._last_step_at = self._last_frame_at = self._next_step_at = None
        self._step_times.clear()

    def _keep_pace(self) -> None:
        """
        Step on a clock of ``1 / pace`` ticks: a step that came late (a slow render, the learner holding the
        interpreter) is made up by the next ones starting without a wait, so the pace holds on average as long as
        steps take less than a tick on average; a lag over :data:`MAX_LAG_TICKS` ticks is forgotten instead (no
        burst of catching up after a long stall).
        """
        now = self.source.clock()
        if self._last_step_at is not None:
            period = 1.0 / self.source.pace
            due = (self._next_step_at if self._next_step_at is not None else self._last_step_at) + period
            # late by more than LATE_TICKS: a learner beside the stepping should give way (ConcurrentLearner)
            self.lagging = now - due > LATE_TICKS * period
            if due > now:
                self.sleep(due - now)
                now = self.source.clock()
            elif now - due > MAX_LAG_TICKS * period:
                due = now
            self._next_step_at = due
            self.paced_steps += 1
            self.paced_seconds += now - self._last_step_at
        self._last_step_at = now
        self._step_times.append(now)

    @property
    def achieved_pace(self) -> float | None:
        """Steps per second over the last (up to) 50 steps since the last pause."""
        if len(self._step_times) < 2:
            return None
        span = self._step_times[-1] - self._step_times[0]
        return (len(self._step_times) - 1) / span if span > 0 else None

    @property
    def session_pace(self) -> float | None:
        """Steps per second over the whole session, pauses left out: the pace the person saw."""
        return self.paced_steps / self.paced_seconds if self.paced_seconds > 0 else None

    # ------------------------------------------------------------------ credit

    def credit(self, press: Press) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """The offsets (from the latest transition) and weights a press is credited to; empty if none was shown."""
        frames = [(at, index) for at, index in self._shown if at <= press.time]
        if not frames:
            return (), ()
        weights = window_weights(press.time, [at for at, _ in frames], self.window)
        # A reset frame (index None) belongs to no transition: its share of the press is dropped.
        pairs = [
            (self.transitions - index, float(w))
            for (_, index), w in zip(frames, weights, strict=True)
            if index is not None and w > 1e-9  # not a share lost to rounding at the window's edges
        ]
        return tuple(o for o, _ in pairs), tuple(w for _, w in pairs)

    def _feedback(self) -> tuple[int, tuple[int, ...], tuple[float, ...], Press | None]:
        if not self.source.teaching:
            self._pending.clear()
            return 0, (), (), None
        if self.source.mode == "toggle":
            held = self.source.held
            return (held, (0,), (1.0,), None) if held != 0 else (0, (), (), None)
        self._pending.extend(self.source.take_presses())
        while self._pending:
            press = self._pending.popleft()
            offsets, weights = self.credit(press)
            if offsets:
                return press.value, offsets, weights, press
            if self.recorder is not None:
                self.recorder.dropped(press, step=self.transitions, episode=self.episode)
        return 0, (), (), None

    # ------------------------------------------------------------------ showing

    def _show(self, transition: int | None) -> float:
        frame = self.env.render()
        status = {
            "step": self.transitions,
            "episode": self.episode,
            "return": round(self.episode_return, 3),
            "success": bool(self._last_info.get("is_success", False)),
            "feedback_given": self.feedback_given,
            "achieved_steps_per_second": self.achieved_pace,
            **self.source.controls(),
        }
        if self.status_fn is not None:
            status.update(self.status_fn())
        data = self.encode(np.asarray(frame)) if frame is not None else b""
        shown_at = self.source.publish(data, status).published_at
        if self._last_frame_at is not None and shown_at - self._last_frame_at > GAP_REPORTED:
            self.frame_gaps.append(shown_at - self._last_frame_at)
        self._last_frame_at = shown_at
        self._shown.append((shown_at, transition))
        horizon = shown_at - self.window[1] - 1.0
        while len(self._shown) > 1 and self._shown[1][0] < horizon:  # keep the frame on screen at the horizon
            self._shown.popleft()
        return shown_at
