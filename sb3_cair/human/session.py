"""
Recorded teaching sessions: one JSON-lines file per session, written as it happens (a crash or Ctrl-C loses at most
the line being written), and two ways to use it again.

Format (``format`` 2; format 1, without control records, is read too), one JSON object a line:

- the first line, ``{"type": "session", "format": 2, "env_id": ..., "window": [lo, hi], "steps_per_second": ...,
  "feedback_key": ..., "started_at": <ISO wall time>, "clock_start": <source clock at the start>, ...}``;
- ``{"type": "press", "time": t, "value": v, "mode": "press" | "toggle", "client": ..., "step": k, "episode": e}``
  for every signal the person gave (a toggle's 0 is a clear); ``"type": "dropped"`` for a press that named no
  shown transition (before the first frame, or about a reset frame only);
- ``{"type": "control", "time": t, "control": "pause" | "resume" | "pace" | "mode" | "stop_teaching", "value": v,
  "client": ..., "step": k, "episode": e}`` for every change of the session's controls (``value``: the pace or the
  mode; ``step``: the transitions so far when the learner saw it);
- ``{"type": "reset", "episode": e, "shown_at": s}`` when an episode starts (its first frame belongs to no
  transition);
- ``{"type": "step", "step": k, "episode": e, "shown_at": s, "feedback": v, "steps_ago": [...], "weights": [...],
  "press_time": t | null, "obs": ..., "action": ..., "next_obs": ..., "reward": r, "terminated": b, "truncated": b}``
  for every transition ``k`` (1, 2, ...): the feedback it carried (about transitions ``k - d`` for ``d`` in
  ``steps_ago``) and the transition itself.

Times are seconds of the session's clock (``time.monotonic`` by default) from ``clock_start``.

:class:`ReplayTeacher` gives a recorded session's feedback again, step by step, for a seeded re-run without the
person; :func:`add_session_feedback` puts a session's credited transitions into a model's feedback buffer, so a new
model starts from a person's earlier feedback.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.common.feedback import FEEDBACK_KEY, steps_ago_key, weights_key
from sb3_cair.human.source import Control, Press

FORMAT = 2
READS = (1, 2)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


class SessionRecorder:
    """
    Writes a session file (see the module docstring), one line per event, flushed as it goes.

    :param path: the file to create (its folder is created; an existing file is refused, so nothing is overwritten)
    :param clock_start: the source clock's value at the start (times are written relative to it)
    :param header: what else the first line records (env id, window, pace, seed, ...)
    """

    def __init__(self, path: str | os.PathLike, clock_start: float = 0.0, **header: Any):
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(f"{self.path} exists: a session file is never overwritten; choose another path.")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.clock_start = float(clock_start)
        self._file: IO[str] | None = open(self.path, "x")  # noqa: SIM115  (kept open for the session)
        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        self._write({"type": "session", "format": FORMAT, "started_at": started, "clock_start": self.clock_start, **header})
        self.steps = 0
        self.presses = 0
        self.dropped_presses = 0

    def _write(self, record: dict[str, Any]) -> None:
        if self._file is None:
            raise ValueError(f"the session file {self.path} is closed.")
        self._file.write(json.dumps(_jsonable(record), separators=(",", ":")) + "\n")
        self._file.flush()

    def _time(self, t: float | None) -> float | None:
        return None if t is None else round(t - self.clock_start, 9)

    def press(self, press: Press, step: int, episode: int) -> None:
        self.presses += 1
        self._write({"type": "press", "time": self._time(press.time), "value": press.value, "mode": press.mode,
                     "client": press.client, "step": step, "episode": episode})  # fmt: skip

    def control(self, event: Control, step: int, episode: int) -> None:
        self._write({"type": "control", "time": self._time(event.time), "control": event.kind, "value": event.value,
                     "client": event.client, "step": step, "episode": episode})  # fmt: skip

    def reset(self, episode: int, shown_at: float) -> None:
        self._write({"type": "reset", "episode": episode, "shown_at": self._time(shown_at)})

    def dropped(self, press: Press, step: int, episode: int) -> None:
        self.dropped_presses += 1
        self._write(
            {"type": "dropped", "time": self._time(press.time), "value": press.value, "step": step, "episode": episode}
        )

    def step(self, *, step: int, episode: int, shown_at: float, feedback: int, steps_ago: tuple[int, ...],
             weights: tuple[float, ...], press: Press | None, **transition: Any) -> None:  # fmt: skip
        self.steps += 1
        self._write({"type": "step", "step": step, "episode": episode, "shown_at": self._time(shown_at),
                     "feedback": feedback, "steps_ago": list(steps_ago), "weights": [round(w, 9) for w in weights],
                     "press_time": self._time(press.time if press else None), **transition})  # fmt: skip

    @property
    def closed(self) -> bool:
        return self._file is None

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Session:
    """A session file read back: ``header``, ``presses`` (with ``dropped``), ``resets``, ``steps`` (by step index),
    ``controls`` (pause, resume, pace, mode and stop-teaching events, in order) and ``frames``: every frame shown, in
    the order shown, as (time, transition index, or None for an episode's first)."""

    def __init__(
        self,
        header: dict[str, Any],
        presses: list[dict],
        dropped: list[dict],
        steps: dict[int, dict],
        resets: list[dict],
        controls: list[dict] | None = None,
    ):
        self.header, self.presses, self.dropped, self.steps, self.resets = header, presses, dropped, steps, resets
        self.controls: list[dict] = controls if controls is not None else []
        self.frames: list[tuple[float, int | None]] = []

    @property
    def feedback_steps(self) -> list[dict]:
        """The step records that carried feedback, in order."""
        return [record for _, record in sorted(self.steps.items()) if record["feedback"] != 0]


def _lines(path: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    with open(path, encoding="utf-8") as file:
        for number, line in enumerate(file, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as error:
                raise ValueError(f"{path}:{number} is not JSON ({error.msg}): not a session file, or a damaged one.") from None
            if not isinstance(record, dict) or "type" not in record:
                raise ValueError(f"{path}:{number} is not a session record (a JSON object with a 'type').")
            yield number, record


def load_session(path: str | os.PathLike) -> Session:
    """
    Read and check a session file written by :class:`SessionRecorder`.

    :raises ValueError: for a file that is not a session (with the line at fault), or of another format
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no session file at {path}.")
    header: dict[str, Any] | None = None
    presses: list[dict] = []
    dropped: list[dict] = []
    controls: list[dict] = []
    resets: list[dict] = []
    steps: dict[int, dict] = {}
    frames: list[tuple[float, int | None]] = []
    for number, record in _lines(path):
        kind = record["type"]
        if header is None:
            if kind != "session":
                raise ValueError(f"{path}:{number}: a session file starts with its 'session' line, found {kind!r}.")
            if record.get("format") not in READS:
                raise ValueError(
                    f"{path} is a session of format {record.get('format')!r}; this version reads formats {READS}."
                )
            header = record
        elif kind == "press":
            presses.append(record)
        elif kind == "dropped":
            dropped.append(record)
        elif kind == "control":
            controls.append(record)
        elif kind == "reset":
            resets.append(record)
            frames.append((record["shown_at"], None))
        elif kind == "step":
            _check_step(path, number, record)
            steps[int(record["step"])] = record
            frames.append((record["shown_at"], int(record["step"])))
        else:
            raise ValueError(f"{path}:{number}: unknown record type {kind!r}.")
    if header is None:
        raise ValueError(f"{path} is empty: not a session file.")
    session = Session(header, presses, dropped, steps, resets, controls)
    session.frames = frames
    return session


def _check_step(path: Path, number: int, record: dict[str, Any]) -> None:
    try:
        ok = (
            isinstance(record["step"], int)
            and record["feedback"] in (-1, 0, 1)
            and len(record["steps_ago"]) == len(record["weights"])
            and all(isinstance(d, int) and d >= 0 for d in record["steps_ago"])
            and all(math.isfinite(w) and w >= 0 for w in record["weights"])
        )
    except (KeyError, TypeError):
        ok = False
    if not ok:
        raise ValueError(f"{path}:{number}: a malformed step record (step, feedback, steps_ago, weights).")


class ReplayTeacher(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Gives a recorded session's feedback again: at transition ``k`` (counted from the first reset) the feedback,
    offsets and weights that transition ``k`` carried in the session. With the same seeds, a re-run of the same
    training gets the same feedback on the same steps, without the person. If the actions taken stop matching the
    recorded ones (a different seed or model), it warns once: the feedback is then about a different run. After
    the recorded steps, silence.

    :param env: the same environment the session was recorded on (no other teacher)
    :param session: a session file's path, or a :class:`Session`
    :param key: the ``info`` key to write
    """

    def __init__(self, env: gym.Env, session: str | os.PathLike | Session, key: str = FEEDBACK_KEY):
        gym.utils.RecordConstructorArgs.__init__(
            self, session=str(session) if not isinstance(session, Session) else None, key=key
        )
        gym.Wrapper.__init__(self, env)
        self.session = session if isinstance(session, Session) else load_session(session)
        self.key = key
        self.transitions = 0
        self._warned = False

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.transitions += 1
        record = self.session.steps.get(self.transitions)
        if record is None:
            info[self.key] = 0
            return obs, reward, terminated, truncated, info
        if not self._warned and "action" in record and not np.allclose(np.asarray(record["action"]), np.asarray(action)):
            warnings.warn(
                f"ReplayTeacher: the action at step {self.transitions} differs from the recorded one: this run has "
                "diverged from the session (same seed, model and settings reproduce it); its feedback is replayed anyway."
            )
            self._warned = True
        info[self.key] = int(record["feedback"])
        if record["feedback"] != 0:
            info[steps_ago_key(self.key)] = list(record["steps_ago"])
            info[weights_key(self.key)] = list(record["weights"])
        return obs, reward, terminated, truncated, info


def add_session_feedback(model: Any, session: str | os.PathLike | Session) -> int:
    """
    Put a session's credited transitions into ``model``'s feedback buffer (CAIR's Teach buffer, DQN-TAMER's H
    buffer), as if the model had collected them, so that a new model starts from a person's earlier feedback.
    Returns the number of transitions added.

    :param model: a CAIR, DQNTAMER or DeepTAMER model on the same observation and action spaces
    :param session: a session file's path, or a :class:`Session`
    """
    session = session if isinstance(session, Session) else load_session(session)
    if not callable(getattr(model, "_credit", None)):
        raise ValueError(f"add_session_feedback needs a model of this package (CAIR, DQNTAMER, DeepTAMER), got {model!r}.")
    obs_space, action_space = model.observation_space, model.action_space
    added = 0
    for record in session.feedback_steps:
        for offset, weight in zip(record["steps_ago"], record["weights"], strict=True):
            about = session.steps.get(record["step"] - offset)
            if about is None:
                continue  # a transition the file does not hold (recorded before the session started)
            obs, next_obs = _as_batch(about["obs"], obs_space), _as_batch(about["next_obs"], obs_space)
            action = np.asarray(about["action"], dtype=np.float32).reshape(1, -1)
            if isinstance(action_space, gym.spaces.Box):
                action = model.policy.scale_action(action)  # the buffer holds actions in [-1, 1]
            timeout = bool(about["truncated"]) and not bool(about["terminated"])
            done = bool(about["terminated"]) or bool(about["truncated"])
            model._credit(
                obs, next_obs, action, int(record["feedback"]), done, {"TimeLimit.truncated": timeout}, float(weight)
            )
            added += 1
    return added


def _as_batch(value: Any, space: gym.Space) -> Any:
    if isinstance(space, gym.spaces.Dict):
        return {k: np.asarray(v, dtype=space[k].dtype).reshape((1, *(space[k].shape or ()))) for k, v in value.items()}
    return np.asarray(value, dtype=space.dtype).reshape((1, *(space.shape or ())))
