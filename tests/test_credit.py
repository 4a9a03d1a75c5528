"""The credit rule for feedback about the recent past (Deep TAMER's uniform reaction-delay window), against an
independent computation: the reaction delay sampled finely over the window, each sample credited to the frame
that was on screen at that time."""

import numpy as np
import pytest

from sb3_cair.common.credit import DEEP_TAMER_WINDOW, steps_in_window, window_weights
from sb3_cair.common.feedback import validate_steps_ago


def by_sampling(feedback_time, shown_at, window, n=200_000):
    lo, hi = window
    delays = lo + (np.arange(n) + 0.5) * (hi - lo) / n  # midpoints: the uniform density, finely
    seen = feedback_time - delays
    frame = np.searchsorted(np.asarray(shown_at), seen, side="right") - 1  # the frame on screen at that time
    counts = np.bincount(frame[frame >= 0], minlength=len(shown_at))
    return counts / n


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("window", [DEEP_TAMER_WINDOW, (0.1, 0.8), (0.0, 0.35)])
def test_wall_time_weights_match_an_independent_computation(seed, window):
    rng = np.random.default_rng(seed)
    shown_at = np.cumsum(rng.uniform(0.02, 0.3, size=40))  # frames at an uneven pace
    feedback_time = shown_at[-1] + rng.uniform(0.0, 0.3)
    weights = window_weights(feedback_time, shown_at, window)
    np.testing.assert_allclose(weights, by_sampling(feedback_time, shown_at, window), atol=2e-4)
    assert np.all(weights >= 0) and weights.sum() <= 1 + 1e-9


def test_frames_outside_the_window_get_nothing_and_a_covered_window_sums_to_one():
    shown_at = np.arange(0.0, 10.0, 0.1)
    weights = window_weights(10.0, shown_at)
    assert weights.sum() == pytest.approx(1.0)
    credited = np.nonzero(weights > 1e-12)[0]
    # Frames shown from 6.0 s to 9.8 s are 0.2 to 4 s before the signal.
    assert shown_at[credited[0]] == pytest.approx(6.0) and shown_at[credited[-1]] == pytest.approx(9.7)
    np.testing.assert_allclose(weights[credited], 0.1 / 3.8)
    # Too few frames to cover the window: the weights say how much of it they cover.
    assert window_weights(10.0, [9.0], (0.2, 4.0)).sum() == pytest.approx(0.8 / 3.8)
    assert window_weights(10.0, [], (0.2, 4.0)).size == 0


def test_steps_in_window_at_a_fixed_pace():
    offsets, weights = steps_in_window(0.1)  # Deep TAMER's window at 10 steps per second
    assert offsets == tuple(range(2, 40)) and weights == pytest.approx(np.full(38, 1 / 38))
    offsets, weights = steps_in_window(0.1, (0.1, 0.8))  # a person's window
    assert offsets == tuple(range(1, 8)) and weights == pytest.approx(np.full(7, 1 / 7))
    offsets, weights = steps_in_window(0.3, (0.2, 4.0))  # not a multiple of the pace: partial weights at both ends
    assert offsets == tuple(range(0, 14))
    assert weights[0] == pytest.approx(0.1 / 3.8) and weights[-1] == pytest.approx((4.0 - 3.9) / 3.8)
    assert weights.sum() == pytest.approx(1.0)
    # The offsets are what the feedback contract takes.
    assert validate_steps_ago(list(offsets), "feedback_steps_ago", horizon=64) == offsets


def test_the_same_rule_in_steps_and_in_wall_time():
    offsets, weights = steps_in_window(0.25, (0.3, 2.2))
    shown_at = np.arange(-5.0, 0.0, 0.25)  # 20 frames, the last shown during the final 0.25 s
    wall = window_weights(0.0, shown_at, (0.3, 2.2))[::-1]  # offset order: latest first
    assert tuple(np.nonzero(wall > 1e-12)[0]) == offsets
    np.testing.assert_allclose(wall[list(offsets)], weights)


@pytest.mark.parametrize("window", [(0.5, 0.5), (0.8, 0.1), (-0.1, 1.0), (0.0, float("inf")), (1.0,), "ab", None])
def test_bad_windows_are_refused(window):
    with pytest.raises(ValueError, match="window must be"):
        window_weights(1.0, [0.0], window)
    with pytest.raises(ValueError, match="window must be"):
        steps_in_window(0.1, window)


def test_bad_times_and_paces_are_refused():
    with pytest.raises(ValueError, match="non-decreasing"):
        window_weights(5.0, [0.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="non-decreasing"):
        window_weights(5.0, [0.0, float("nan")])
    with pytest.raises(ValueError, match="comes after the feedback"):
        window_weights(1.0, [0.0, 2.0])
    for pace in (0, -0.1, float("nan"), "0.1", None, True):
        with pytest.raises(ValueError, match="step_seconds must be a positive number"):
            steps_in_window(pace)
