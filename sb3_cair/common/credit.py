"""
Credit assignment for feedback about the recent past (Deep TAMER, Warnell et al. 2018): a signal given at time
``t`` is about what the teacher saw between ``t - hi`` and ``t - lo`` seconds, the delay of a reaction being taken
as uniformly distributed over ``[lo, hi]``. A transition whose frame was on screen over ``[start, end)`` gets the
weight ``P(delay in [t - end, t - start])``, the overlap of that interval with ``[lo, hi]`` divided by ``hi - lo``.

Two forms of the same rule: :func:`window_weights` in wall time (a person pressing a key while frames are shown
at whatever pace), :func:`steps_in_window` in steps for a simulated teacher at a fixed pace (it returns offsets
for the ``feedback_steps_ago`` contract of :mod:`sb3_cair.common.feedback`, with their weights).

Defaults: Deep TAMER's window, 0.2 s to 4 s. A person's key presses on a live task are usually credited to a
shorter one (the TAMER literature uses 0.1 s to 0.8 s); both are parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

DEEP_TAMER_WINDOW = (0.2, 4.0)


def check_window(window: Sequence[float]) -> tuple[float, float]:
    """A credit window (lo, hi) in seconds with 0 <= lo < hi, as floats; anything else is a ValueError."""
    try:
        lo, hi = (float(w) for w in window)
    except (TypeError, ValueError):
        raise ValueError(f"window must be (lo, hi) in seconds, got {window!r}.") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
        raise ValueError(f"window must be (lo, hi) seconds with 0 <= lo < hi, got {window!r}.")
    return lo, hi


def window_weights(
    feedback_time: float, shown_at: Sequence[float] | np.ndarray, window: Sequence[float] = DEEP_TAMER_WINDOW
) -> np.ndarray:
    """
    The weight of each shown frame for a signal at ``feedback_time``: frame ``i`` was on screen from
    ``shown_at[i]`` until ``shown_at[i + 1]`` (the last one until ``feedback_time``). Weights are in [0, 1] and
    sum to at most 1 (exactly 1 when the frames cover the whole window).

    :param feedback_time: when the signal was given (same clock as ``shown_at``)
    :param shown_at: when each frame appeared, non-decreasing, none after ``feedback_time``
    :param window: (lo, hi): the shortest and longest reaction delay credited, in seconds
    """
    lo, hi = check_window(window)
    starts = np.asarray(shown_at, dtype=np.float64).reshape(-1)
    if starts.size and (not np.all(np.isfinite(starts)) or np.any(np.diff(starts) < 0)):
        raise ValueError("shown_at must be finite times in non-decreasing order.")
    if starts.size and starts[-1] > feedback_time:
        raise ValueError(f"a frame shown at {starts[-1]} comes after the feedback at {feedback_time}: use one clock.")
    ends = np.append(starts[1:], feedback_time)
    # Delays at which the teacher would have been reacting to frame i: [t - end, t - start].
    overlap = np.minimum(feedback_time - starts, hi) - np.maximum(feedback_time - ends, lo)
    return np.clip(overlap, 0.0, None) / (hi - lo)


def steps_in_window(step_seconds: float, window: Sequence[float] = DEEP_TAMER_WINDOW) -> tuple[tuple[int, ...], np.ndarray]:
    """
    The same rule for a teacher at a fixed pace, in steps: a signal given right after the latest transition
    (offset 0, shown during the last ``step_seconds``) is credited to the offsets returned, with their weights
    (those with weight 0 left out). For ``feedback_steps_ago``.

    >>> offsets, weights = steps_in_window(0.1)  # 10 steps a second, Deep TAMER's 0.2-4 s
    >>> offsets[0], offsets[-1], len(offsets), round(float(weights.sum()), 6)
    (2, 39, 38, 1.0)

    :param step_seconds: how long each step's frame is shown
    :param window: (lo, hi) in seconds
    """
    number = isinstance(step_seconds, (int, float)) and not isinstance(step_seconds, bool)
    if not (number and math.isfinite(step_seconds) and step_seconds > 0):
        raise ValueError(f"step_seconds must be a positive number of seconds, got {step_seconds!r}.")
    lo, hi = check_window(window)
    n = math.ceil(hi / step_seconds - 1e-9) + 1
    offsets = np.arange(n)
    # Offset d was shown from (d + 1) steps before the signal until d steps before it.
    weights = window_weights(0.0, -(offsets[::-1] + 1) * step_seconds, (lo, hi))[::-1]
    keep = weights > 1e-12
    return tuple(int(d) for d in offsets[keep]), weights[keep]
