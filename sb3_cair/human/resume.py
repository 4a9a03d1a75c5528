"""
Live sessions that outlive their process. ``python -m sb3_cair.teach`` takes a checkpoint every
``--checkpoint-every`` steps and when it ends (:class:`LiveCheckpoint`: the model, its replay buffers and what the
session tracked, written so that a kill at any moment leaves the previous checkpoint whole); a session that died
anyway (``kill -9``, a crash, a machine gone) or ended goes on from its latest checkpoint with::

    python -m sb3_cair.teach --resume teach_runs/RobotPushMulti-v0_20261221-210000

The resumed sitting records into a session file of its own beside the first (``session-2.jsonl``, ``-3``...: its
header's ``resumes_from`` is the checkpoint's step, its steps are numbered on from there), so nothing recorded is
rewritten; what the first sitting did after its last checkpoint is in its file but not in the model, and the summary
names each sitting's file and step. Replay buffers are written with their filled rows only
(:func:`~sb3_cair.common.buffers.filled_rows_only`), so a checkpoint is megabytes, not the buffers' full capacity.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

from sb3_cair.common.checkpoints import AtomicCheckpointCallback, latest_checkpoint

#: The checkpoints' folder in a run folder, and their files' prefix.
CHECKPOINTS, PREFIX = "checkpoints", "live"
#: What the command tracked, written beside each checkpoint.
HISTORY = "history.json"
#: The history's lists whose entries are per step (the rest are per episode, or per control, with a "step").
PER_STEP = ("step", "feedback", "trust")


class LiveCheckpoint(AtomicCheckpointCallback):
    """
    :class:`~sb3_cair.common.checkpoints.AtomicCheckpointCallback` for a live session: every ``save_freq`` steps
    (and once more at the end, :meth:`save_checkpoint`), the model and its buffers into ``<run_dir>/checkpoints``
    (the latest only), with ``history`` (the command's per-step and per-episode lists, JSON values) written before
    them. With a :class:`~sb3_cair.human.concurrent.ConcurrentLearner`, the learner makes no update while it is taken.
    """

    def __init__(self, save_freq: int, run_dir: str | os.PathLike, history: dict[str, list], learner: Any = None):
        super().__init__(save_freq, Path(run_dir) / CHECKPOINTS, PREFIX, keep_last=1)
        self.history, self.learner = history, learner
        earlier = latest_checkpoint(self.save_path, PREFIX)  # (a resumed session's: deleted once a newer is whole)
        if earlier is not None:
            self._saved.append([earlier[part] for part in ("model", "replay_buffer") if earlier[part] is not None])

    def save_checkpoint(self) -> Path:
        folder = Path(self.save_path)
        folder.mkdir(parents=True, exist_ok=True)
        with self.learner.as_saved() if self.learner is not None else contextlib.nullcontext():
            temporary = folder / f".{HISTORY}.tmp"
            temporary.write_text(json.dumps({"num_timesteps": int(self.model.num_timesteps), **self.history}))
            os.replace(temporary, folder / HISTORY)
            return super().save_checkpoint()


def history_until(history: dict[str, list], steps: int) -> dict[str, list]:
    """``history`` as it was at ``steps``: what a checkpoint's history recorded after it (written first) left out."""
    kept: dict[str, list] = {}
    for key, values in history.items():
        if key == "num_timesteps":
            continue
        if key in PER_STEP:
            kept[key] = values[:steps]
        elif key.startswith("episode_"):
            kept[key] = values[: sum(1 for end in history["episode_end_step"] if end <= steps)]
        else:  # records with a step ("episodes": end_step; "over_time": step)
            kept[key] = [v for v in values if isinstance(v, dict) and int(v.get("end_step") or v.get("step") or 0) <= steps]
    return kept


def sessions_of(run_dir: str | os.PathLike) -> list[Path]:
    """The session files of a run folder, in the order they were recorded (``session.jsonl``, then each resumed)."""
    folder = Path(run_dir)
    resumed = [p for p in folder.glob("session-*.jsonl") if p.stem.split("-", 1)[1].isdigit()]
    return [p for p in [folder / "session.jsonl", *sorted(resumed, key=lambda p: int(p.stem.split("-", 1)[1]))] if p.exists()]


def resume_point(run_dir: str | os.PathLike) -> dict[str, Any]:
    """
    What a resumed session goes on from: the first sitting's header (``env_id``, ``algo``, ``n_timesteps``...), the
    checkpoint's ``num_timesteps`` and files, and the ``history`` until then.

    :raises ValueError: saying what to do, for a folder that is not a live session's or has no checkpoint yet
    """
    folder = Path(run_dir)
    sessions = sessions_of(folder)
    if not folder.is_dir() or not sessions:
        raise ValueError(f"{folder} is not a teaching session's folder (no session.jsonl): give the folder the run printed.")
    with open(sessions[0], encoding="utf-8") as file:
        header = json.loads(file.readline())
    checkpoint = latest_checkpoint(folder / CHECKPOINTS, PREFIX)
    if checkpoint is None:
        raise ValueError(
            f"{folder} has no checkpoint: the session ended before its first one (every --checkpoint-every steps). "
            "Its session.jsonl keeps what the person did (sb3_cair.human.add_session_feedback puts it into a new "
            "model); start a new session."
        )
    steps = int(checkpoint["num_timesteps"])
    recorded = json.loads((folder / CHECKPOINTS / HISTORY).read_text())
    if int(recorded["num_timesteps"]) < steps:
        raise ValueError(
            f"{folder / CHECKPOINTS / HISTORY} is older than the checkpoint it belongs to: the folder was altered."
        )
    return {"header": header, "num_timesteps": steps, "checkpoint": checkpoint, "history": history_until(recorded, steps)}


def sittings_history(run_dir: str | os.PathLike) -> dict[str, list]:
    """
    The presses, toggle holds and controls of every sitting of a run (:func:`~sb3_cair.human.summary.history_from_session`
    of each session file, joined), each sitting's up to the step the next went on from: what the model kept.
    """
    from sb3_cair.human.session import load_session
    from sb3_cair.human.summary import history_from_session

    sessions = [load_session(path) for path in sessions_of(run_dir)]
    starts = [int(session.header.get("resumes_from", 0)) for session in sessions]
    joined: dict[str, list] = {"presses": [], "holds": [], "controls": []}
    for session, until in zip(sessions, [*starts[1:], None], strict=True):
        part = history_from_session(session)
        for key, values in part.items():
            joined[key] += [v for v in values if until is None or v[0] <= until]
    return joined
