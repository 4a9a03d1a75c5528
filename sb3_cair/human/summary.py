"""
A teaching session's summary figure (``summary.png`` of ``python -m sb3_cair.teach``), drawn from what the command
tracked while it ran and from the session's record (:mod:`sb3_cair.human.session`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def rolling_mean(values: list[float], window: int = 10) -> np.ndarray:
    """The mean of each value and the ``window - 1`` before it (fewer at the start), NaNs left out."""
    array = np.asarray(values, dtype=float)
    out = np.full(len(array), np.nan)
    for i in range(len(array)):
        part = array[max(0, i - window + 1) : i + 1]
        if np.isfinite(part).any():
            out[i] = np.nanmean(part)
    return out


def _presses_panel(axis: Any, presses: list, holds: list, starts: np.ndarray, ends: np.ndarray) -> None:
    """The good and bad presses of each episode as bars, toggle holds as spans."""
    width = np.maximum(ends - starts, 1.0) * 0.4
    for offset, value, name, colour in ((0.0, 1, "good", "tab:green"), (1.0, -1, "bad", "tab:red")):
        counts = [sum(1 for step, v, mode in presses if v == value and mode == "press" and a < step <= b)
                  for a, b in zip(starts, ends, strict=True)]  # fmt: skip
        total = sum(1 for _, v, mode in presses if v == value and mode == "press")
        axis.bar(starts + offset * width, counts, width=width, align="edge", color=colour, label=f"{name} ({total})")
    for start, end, value in holds:  # toggle holds: one span each
        axis.axvspan(start, end, color="tab:green" if value > 0 else "tab:red", alpha=0.3, lw=0)
    axis.set_ylabel("presses per episode")
    axis.legend(loc="upper right", fontsize="small")


def _env_alone_spans(axis: Any, alone: list, starts: np.ndarray, ends: np.ndarray) -> bool:
    """The episodes Env's actor acted alone as light blue spans; whether there was one. A session resumed from one
    recorded before these were has none for its first episodes."""
    alone = [False] * (len(ends) - len(alone)) + list(alone)
    for start, end, acted_alone in zip(starts, ends, alone, strict=True):
        if acted_alone:
            axis.axvspan(start, end, color="tab:blue", alpha=0.12, lw=0)
    return any(alone)


def summary_figure(history: dict[str, list], path: Path, reference: dict[str, Any] | None = None) -> None:
    """
    The session at a glance, one panel each, a panel only where the session has its data: the person's presses per
    episode (toggle holds shaded); the task's own measure per episode with its mean over the last 10 (on Robot Push
    Multi whether the ball reached a goal and left the table, and the success; elsewhere the return), with
    ``reference`` (:func:`sb3_cair.human.progress.no_teacher_reference`: the same entry without a teacher) dashed
    over the session's steps, and the episodes Env's actor acted alone (CAIR's ``env_episode_share``) as light blue
    spans; the trust. Pauses are grey spans on every panel, stopping teaching a dashed line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ends = np.asarray(history["episode_end_step"], dtype=float)
    starts = np.concatenate([[0.0], ends[:-1]]) if len(ends) else ends
    ball = "episode_ever_at_goal" in history and np.isfinite(np.asarray(history["episode_ever_at_goal"], float)).any()
    success = np.asarray(history["episode_success"], dtype=float)
    trust = np.asarray(history["trust"], dtype=float)
    presses = history["presses"]  # (step, value, mode) of every signal the person gave
    taught = bool(presses or history["holds"])
    panels = [*(["presses"] * taught), "ball" if ball else "return", *(["trust"] if np.isfinite(trust).any() else [])]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.5 * len(panels)), sharex=True, squeeze=False)
    axes = axes[:, 0]
    if taught:
        _presses_panel(axes[0], presses, history["holds"], starts, ends)
    measure = axes[panels.index("ball" if ball else "return")]
    if ball:
        for key, label, colour in (("episode_ever_at_goal", "ball reached a goal", "tab:green"),
                                   ("episode_ball_off_table", "ball off the table", "tab:red")):  # fmt: skip
            values = np.asarray(history[key], dtype=float)
            measure.plot(ends, values, ".", ms=4, color=colour, alpha=0.5)
            measure.plot(ends, rolling_mean(list(values)), color=colour, label=f"{label} (mean of 10)")
        if np.isfinite(success).any():
            measure.plot(ends, rolling_mean(list(success)), color="tab:purple", label="success (mean of 10)")
        measure.set_ylim(-0.05, 1.05)
        measure.set_ylabel("per episode")
    else:
        returns = np.asarray(history["episode_return"], dtype=float)
        measure.plot(ends, returns, ".", ms=4, color="tab:orange", alpha=0.5)
        measure.plot(ends, rolling_mean(list(returns)), color="tab:orange", label="return (mean of 10)")
        measure.set_ylabel("return per episode")
    alone = _env_alone_spans(measure, history.get("episode_env_alone", []), starts, ends)
    if reference is not None and len(ends) and reference["measure"] == ("success" if ball else "return"):
        steps = np.asarray(reference["steps"], dtype=float)
        shown = steps <= ends.max()  # within the session's steps (the axis is the session's)
        label = reference["label"] if shown.any() else f"{reference['label']}: its first point is at {steps[0]:,.0f} steps"
        measure.plot(steps[shown], np.asarray(reference["mean"], dtype=float)[shown], "--", color="grey", marker="o",
                     ms=3, label=label)  # fmt: skip
    if len(ends):
        measure.legend(loc="upper left", fontsize="small")
    if "trust" in panels:
        axes[panels.index("trust")].plot(np.asarray(history["step"]), trust, color="tab:blue")
        axes[panels.index("trust")].set_ylabel("trust in Teach (0-1)")
    paused_at = None
    for step, kind in history["controls"]:  # pauses as spans, stopping teaching as a line, on every panel
        if kind == "pause":
            paused_at = step
        elif kind == "resume" and paused_at is not None:
            for axis in axes:
                axis.axvspan(paused_at, max(step, paused_at + 1), color="grey", alpha=0.3, lw=0)
            paused_at = None
        elif kind == "stop_teaching":
            for axis in axes:
                axis.axvline(step, color="black", ls="--", lw=1)
    axes[0].set_title("grey: paused, dashed: stop teaching, shaded green / red: toggle held"
                      + (", light blue: the robot acted alone" if alone else "")
                      + ("" if taught else " (no signal given)"), fontsize="small")  # fmt: skip
    axes[-1].set_xlabel("env steps")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def history_from_session(session: Any) -> dict[str, list]:
    """The presses, toggle holds and control events of a session record, as :func:`summary_figure` draws them."""
    presses = [(int(p["step"]), int(p["value"]), p["mode"]) for p in session.presses]
    holds: list[tuple[int, int, int]] = []
    start: tuple[int, int] | None = None
    for step, value, mode in presses:
        if mode != "toggle":
            continue
        if start is not None:
            holds.append((start[0], step, start[1]))
        start = (step, value) if value != 0 else None
    for record in session.controls:  # switching mode or stopping ends a hold
        if start is not None and record["control"] in ("mode", "stop_teaching") and record["step"] >= start[0]:
            holds.append((start[0], int(record["step"]), start[1]))
            start = None
    if start is not None:
        holds.append((start[0], max(session.steps, default=start[0]), start[1]))
    controls = [(int(c["step"]), c["control"]) for c in session.controls]
    return {"presses": presses, "holds": holds, "controls": controls}
