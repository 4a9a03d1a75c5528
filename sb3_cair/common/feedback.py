"""
The feedback contract between teachers and learners.

A teacher (a Gymnasium wrapper, see :mod:`sb3_cair.teachers`) writes one value per step into the step's
``info`` dict; CAIR reads it back from the infos that reach its replay buffer. The layout is::

    info["feedback"]            # -1 (bad), +1 (good) or 0 (the teacher said nothing this step)
    info["feedback_steps_ago"]  # optional: which earlier transition(s) the feedback is about
    info["feedback_weights"]    # optional: with several offsets, each one's share of the feedback

``feedback_steps_ago`` counts transitions of the same environment (across episode resets): 0 is the
transition that produced this ``info`` (the default when the key is absent), ``d`` the one taken ``d``
steps earlier. A delayed teacher reports ``d``; a credit window (a human's key press that is about
several recent steps) reports a sequence of offsets, and the feedback is credited to each of them.
``feedback_weights`` (one non-negative number per offset, summing to at most 1; default: equal shares) says how
likely the feedback is to be about each of them, as Deep TAMER's credit window does
(:mod:`sb3_cair.common.credit`). Deep TAMER and DQN-TAMER weight their feedback model's loss by it; CAIR credits
every offset in full (its Teach learner's reward is the feedback itself) and reads the weights only to check them.

Silence (0) is never a reward of 0 for the Teach learner: such steps are not stored for it at all.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Default ``info`` key under which teachers write their feedback.
FEEDBACK_KEY = "feedback"
#: Suffix of the key (``"feedback_steps_ago"`` by default) that says which earlier transition the feedback is about.
STEPS_AGO_SUFFIX = "_steps_ago"
#: Suffix of the key (``"feedback_weights"`` by default) that holds each credited offset's share of the feedback.
WEIGHTS_SUFFIX = "_weights"

VALID_FEEDBACK = (-1, 0, 1)


def steps_ago_key(feedback_key: str = FEEDBACK_KEY) -> str:
    """The ``info`` key that holds the credit offsets for ``feedback_key``."""
    return feedback_key + STEPS_AGO_SUFFIX


def weights_key(feedback_key: str = FEEDBACK_KEY) -> str:
    """The ``info`` key that holds the credit weights for ``feedback_key``."""
    return feedback_key + WEIGHTS_SUFFIX


def validate_feedback(value: Any, key: str = FEEDBACK_KEY, where: str = "") -> int:
    """
    Check one feedback value and return it as an ``int`` in ``{-1, 0, 1}``.

    :param value: what the teacher wrote (an int, a float equal to -1, 0 or 1, or a 0-d array of one)
    :param key: the info key it was read from (for the error message)
    :param where: extra context for the error message, e.g. ``" (env 1)"``
    :raises ValueError: for NaN, booleans, non-numbers and numbers other than -1, 0, +1
    """
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(
            f"info[{key!r}]{where} must be a number in {{-1, 0, +1}} (0 = no feedback this step), "
            f"got {value!r} of type {type(value).__name__}."
        )
    if math.isnan(float(value)) or float(value) not in VALID_FEEDBACK:
        raise ValueError(f"info[{key!r}]{where} must be -1, 0 or +1 (0 = no feedback this step), got {value!r}.")
    return int(float(value))


def validate_steps_ago(value: Any, key: str, horizon: int, where: str = "") -> tuple[int, ...]:
    """
    Check the credit offsets of one step and return them as a tuple of non-negative ints.

    :param value: ``None`` (meaning ``0``), an int (or a 0-d integer array), or a sequence of ints
    :param key: the info key it was read from (for the error message)
    :param horizon: the largest offset the learner can still credit
    :param where: extra context for the error message
    :raises ValueError: for negative, non-integer or too large offsets, or an empty sequence
    """
    if value is None:
        return (0,)
    if isinstance(value, np.ndarray) and value.ndim == 0:  # a 0-d array, as validate_feedback accepts
        value = value.item()
    offsets = tuple(value) if isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, str) else (value,)
    if len(offsets) == 0:
        raise ValueError(f"info[{key!r}]{where} is empty: give at least one offset (0 = this transition).")
    result = []
    for offset in offsets:
        if isinstance(offset, (bool, np.bool_)) or not isinstance(offset, numbers.Integral) or int(offset) < 0:
            raise ValueError(f"info[{key!r}]{where} must hold non-negative integers (0 = this transition), got {value!r}.")
        offset = int(offset)
        if offset > horizon:
            raise ValueError(
                f"info[{key!r}]{where} refers to a transition {offset} steps ago, but the learner keeps only the "
                f"last {horizon} (raise `feedback_horizon` to credit older transitions)."
            )
        result.append(offset)
    return tuple(result)


def validate_weights(value: Any, key: str, n_offsets: int, where: str = "") -> tuple[float, ...]:
    """
    Check the credit weights of one step and return them as a tuple of floats, one per offset.

    :param value: ``None`` (equal shares, ``1 / n_offsets`` each), a number (with one offset) or a sequence
    :param key: the info key it was read from (for the error message)
    :param n_offsets: how many offsets the step credits
    :param where: extra context for the error message
    :raises ValueError: for a length other than the offsets', negative or non-finite weights, or a sum above 1
    """
    if value is None:
        return (1.0 / n_offsets,) * n_offsets
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    weights = tuple(value) if isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, str) else (value,)
    numbers_ok = all(isinstance(w, numbers.Real) and not isinstance(w, (bool, np.bool_)) for w in weights)
    if not numbers_ok or len(weights) != n_offsets:
        raise ValueError(f"info[{key!r}]{where} must hold one number per credited offset ({n_offsets}), got {value!r}.")
    result = tuple(float(w) for w in weights)
    if not all(math.isfinite(w) and w >= 0.0 for w in result) or sum(result) > 1.0 + 1e-6:
        raise ValueError(
            f"info[{key!r}]{where} must hold non-negative shares of the feedback that sum to at most 1, got {value!r}."
        )
    return result


def missing_feedback_error(key: str, where: str, algo: str) -> ValueError:
    """The error raised when a step's info has no feedback: it says how to fix it."""
    return ValueError(
        f"{algo} needs teacher feedback in every step's info under the key {key!r}, but the info{where} has no such key. "
        "Wrap the environment with a teacher from `sb3_cair.teachers` (for instance "
        "`SeeableTeacher(gym.make('BipedalWalker-v3'))`, or `CallableTeacher(env, fn)` for your own rule), "
        "or pass `feedback_key=` if your teacher writes another key."
    )
