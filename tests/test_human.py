"""A person as a teacher: the credit rule in wall time, toggle, pace, recording, replay, the page's server."""

from __future__ import annotations

import json
import threading
import time

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_cair import CAIR
from sb3_cair.human import FeedbackSource, HumanTeacher, ReplayTeacher, SessionRecorder, add_session_feedback, load_session
from sb3_cair.human.server import TeachingServer

TINY = dict(net_arch=[16, 16])


class Ticker(gym.Env):
    """obs = [transitions since the seeded reset / 1000, step in episode / 100]; 12-step episodes; frames 24x32."""

    metadata = {"render_modes": ("rgb_array",), "render_fps": 10}  # noqa: RUF012  (Gymnasium's attribute)
    observation_space = gym.spaces.Box(-10.0, 10.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, render_mode: str | None = "rgb_array"):
        self.render_mode = render_mode
        self.total = 0
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.total / 1000.0, self.t / 100.0], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.total = 0
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.total += 1
        self.t += 1
        return self._obs(), float(-abs(action[0])), False, self.t >= 12, {}

    def render(self):
        return np.full((24, 32, 3), self.total % 256, np.uint8)


class FakeClock:
    """A clock that only moves when the pacing sleeps (or a test says so)."""

    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


def transition_of(obs_row: np.ndarray) -> int:
    """The transition whose starting observation is ``obs_row`` is number total + 1."""
    return round(float(obs_row[0]) * 1000) + 1


def expected_credit(session, press_time: float, window=(0.1, 0.8)) -> dict[int, float]:
    """Independent of the teacher's code: every frame shown (resets included) from the recorded times, each on
    screen until the next one (or the press), overlapped with [t - hi, t - lo] by interval arithmetic."""
    frames = session.frames  # in the order shown (as the file lists them)
    lo, hi = window
    credit: dict[int, float] = {}
    for i, (start, transition) in enumerate(frames):
        if start > press_time:
            break
        end = min(frames[i + 1][0], press_time) if i + 1 < len(frames) else press_time
        overlap = max(0.0, min(end, press_time - lo) - max(start, press_time - hi))
        if overlap / (hi - lo) > 1e-6 and transition is not None:
            credit[transition] = overlap / (hi - lo)
    return credit


class ScriptedPerson(gym.Wrapper):
    """Inside the HumanTeacher: presses the source's buttons at given transitions (the time is the source clock's)."""

    def __init__(self, env, source, script: dict[int, tuple[str, int]]):
        super().__init__(env)
        self.source, self.script, self.n = source, script, 0

    def step(self, action):
        self.n += 1
        if self.n in self.script:
            kind, value = self.script[self.n]
            {"press": self.source.press, "toggle": self.source.toggle, "mode": self.source.set_mode}[kind](value)
        return self.env.step(action)


def scripted_session(tmp_path, script, steps=60, seed=0, name="session.jsonl"):
    clock = FakeClock()
    source = FeedbackSource(steps_per_second=10, clock=clock)
    recorder = SessionRecorder(tmp_path / name, clock_start=clock(), env_id="Ticker")
    env = HumanTeacher(ScriptedPerson(Ticker(), source, script), source, recorder=recorder, sleep=clock.sleep)
    model = CAIR("MlpPolicy", env, learning_starts=20, batch_size=8, policy_kwargs=TINY, seed=seed)
    model.learn(steps)
    recorder.close()
    return model, load_session(tmp_path / name), env


SCRIPT = {5: ("press", 1), 9: ("press", -1), 10: ("press", 1), 14: ("press", 1), 30: ("mode", "toggle"),
          31: ("toggle", 1), 36: ("toggle", -1), 40: ("toggle", 0), 41: ("mode", "press"), 50: ("press", -1)}  # fmt: skip


def test_presses_are_credited_to_the_frames_shown_in_the_window(tmp_path):
    model, session, _ = scripted_session(tmp_path, SCRIPT)
    got: dict[tuple[int, int], int] = {}
    n = model.teach_buffer.size()
    for row, reward in zip(model.teach_buffer.observations[:n, 0], model.teach_buffer.rewards[:n, 0], strict=True):
        key = (transition_of(row), int(reward))
        got[key] = got.get(key, 0) + 1
    expected: dict[tuple[int, int], int] = {}
    for step in session.feedback_steps:
        if step["press_time"] is None:  # toggle: the held value on the step itself
            assert step["steps_ago"] == [0] and step["weights"] == [1.0]
            credited = {step["step"]: 1.0}
        else:
            credited = expected_credit(session, step["press_time"])
            recorded = {step["step"] - d: w for d, w in zip(step["steps_ago"], step["weights"], strict=True)}
            assert recorded.keys() == credited.keys()
            np.testing.assert_allclose(
                [recorded[k] for k in sorted(recorded)], [credited[k] for k in sorted(credited)], atol=1e-6
            )
        for transition in credited:
            key = (transition, step["feedback"])
            expected[key] = expected.get(key, 0) + 1
    assert got == expected
    toggled = [s["step"] for s in session.feedback_steps if s["press_time"] is None]
    assert toggled == list(range(31, 40))  # held from the press at 31 until the clear at 40 (-1 from 36 on)
    assert [session.steps[k]["feedback"] for k in toggled] == [1] * 5 + [-1] * 4
    # At 10 steps a second a press credits the frames shown 0.1-0.8 s before it, 1/7 each; the press during step 5
    # (0.4 s in) finds only frames 1-3 in its window (the rest of the window is before the session).
    press_5, press_9 = [s for s in session.feedback_steps if s["press_time"] is not None][:2]
    assert press_5["step"] == 5 and press_5["steps_ago"] == [4, 3, 2]
    assert press_9["step"] == 9 and press_9["steps_ago"] == [8, 7, 6, 5, 4, 3, 2]
    np.testing.assert_allclose(press_9["weights"], [1 / 7] * 7)


def test_presses_faster_than_steps_wait_their_turn(tmp_path):
    script = {20: ("press", 1), 21: ("press", -1)}
    _, session, _ = scripted_session(tmp_path, script, steps=30)
    clock_source = session.steps  # the second press arrives during step 21 and is delivered there, not lost
    fed = [(s["step"], s["feedback"]) for s in session.feedback_steps]
    assert fed == [(20, 1), (21, -1)] and len(session.presses) == 2
    assert clock_source[21]["press_time"] > clock_source[20]["press_time"]


def test_same_step_presses_are_delivered_on_consecutive_steps(tmp_path):
    clock = FakeClock()
    source = FeedbackSource(clock=clock)
    env = HumanTeacher(Ticker(), source, sleep=clock.sleep)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(1, np.float32))
    source.press(1)
    source.press(-1)
    values = [env.step(np.zeros(1, np.float32))[4]["feedback"] for _ in range(3)]
    assert values == [1, -1, 0]


def test_replayed_session_reproduces_teach_buffer_and_parameters(tmp_path):
    model, _, _ = scripted_session(tmp_path, SCRIPT, steps=60, seed=3)
    replay = CAIR("MlpPolicy", ReplayTeacher(Ticker(render_mode=None), tmp_path / "session.jsonl"), learning_starts=20,
                  batch_size=8, policy_kwargs=TINY, seed=3)  # fmt: skip
    replay.learn(60)
    n = model.teach_buffer.size()
    assert n > 20 and replay.teach_buffer.size() == n
    for name in ("observations", "actions", "rewards", "next_observations"):
        np.testing.assert_array_equal(getattr(replay.teach_buffer, name)[:n], getattr(model.teach_buffer, name)[:n])
    for a, b in zip(model.policy.parameters(), replay.policy.parameters(), strict=True):
        assert th.equal(a, b)


def test_replay_warns_when_the_run_diverges(tmp_path):
    scripted_session(tmp_path, SCRIPT, steps=30, seed=0)
    other = CAIR(
        "MlpPolicy", ReplayTeacher(Ticker(None), tmp_path / "session.jsonl"), learning_starts=5, policy_kwargs=TINY, seed=9
    )
    with pytest.warns(UserWarning, match="diverged"):
        other.learn(30)


def test_a_session_seeds_a_new_models_teach_buffer(tmp_path):
    model, session, _ = scripted_session(tmp_path, SCRIPT, steps=60)
    fresh = CAIR("MlpPolicy", Ticker(None), policy_kwargs=TINY)
    added = add_session_feedback(fresh, session)
    n = model.teach_buffer.size()
    assert added == n == fresh.teach_buffer.size()

    def key(buffer):
        return sorted(
            zip(map(tuple, buffer.observations[:n, 0]), map(tuple, buffer.actions[:n, 0]), buffer.rewards[:n, 0], strict=True)
        )

    assert key(fresh.teach_buffer) == key(model.teach_buffer)


def test_stop_teaching_silences_the_teacher_and_training_goes_on(tmp_path):
    script = {5: ("press", 1), 20: ("press", 1)}
    clock = FakeClock()
    source = FeedbackSource(clock=clock)
    env = HumanTeacher(ScriptedPerson(Ticker(), source, script), source, sleep=clock.sleep)
    model = CAIR("MlpPolicy", env, learning_starts=5, batch_size=4, policy_kwargs=TINY)
    model.learn(10)
    before = model.teach_buffer.size()
    source.stop_teaching()
    model.learn(20, reset_num_timesteps=False)
    assert before > 0 and model.teach_buffer.size() == before and model.replay_buffer.size() == 30


def test_pace_and_pause(tmp_path):
    source = FeedbackSource(steps_per_second=25)
    env = HumanTeacher(Ticker(), source)
    env.reset(seed=0)
    start = time.monotonic()
    for _ in range(25):
        env.step(np.zeros(1, np.float32))
    elapsed = time.monotonic() - start
    assert 0.9 < elapsed < 2.0 and 20 < env.achieved_pace <= 26  # 24 waits of 1/25 s
    source.pause()
    threading.Timer(0.5, source.resume).start()
    start = time.monotonic()
    env.step(np.zeros(1, np.float32))
    assert time.monotonic() - start >= 0.45
    with pytest.raises(ValueError, match="steps_per_second"):
        source.set_pace(1000)


def test_a_late_step_is_made_up_by_the_next_ones_and_a_stall_is_forgotten():
    clock = FakeClock()
    source = FeedbackSource(steps_per_second=10, clock=clock)
    sleeps = []

    def sleep(seconds):
        sleeps.append(round(seconds, 6))
        clock.t += seconds

    env = HumanTeacher(Ticker(), source, sleep=sleep)
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))  # tick 0
    started = clock.t
    lagging = []
    for work in (0.02, 0.15, 0.02, 0.02, 0.02):  # each step's own time; the second is half a tick late
        env.step(np.zeros(1, np.float32))
        lagging.append(env.lagging)
        clock.t += work
    assert lagging == [False, False, True, False, False]  # the step after the late one started late
    env.step(np.zeros(1, np.float32))
    # the steps kept their clock: 6 ticks of 0.1 s in 0.6 s, the late one made up by shorter waits after it
    assert clock.t - started == pytest.approx(0.6) and env.session_pace == pytest.approx(10.0)
    assert sleeps == [0.1, 0.08, 0.03, 0.08, 0.08]  # none before the step after the late one
    clock.t += 5.0  # a stall of 50 ticks: not made up (no burst of 50 steps without a wait)
    env.step(np.zeros(1, np.float32))
    env.step(np.zeros(1, np.float32))
    assert sleeps[-1] == pytest.approx(0.1)


def test_bad_setup_is_refused(tmp_path):
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        HumanTeacher(Ticker(render_mode=None), FeedbackSource())
    with pytest.raises(ValueError, match="window"):
        HumanTeacher(Ticker(), FeedbackSource(), window=(0.8, 0.1))
    source = FeedbackSource()
    for bad in (2, 0, "good", True, 1.5):
        with pytest.raises(ValueError, match="feedback value"):
            source.press(bad)
    with pytest.raises(ValueError, match="mode"):
        source.set_mode("hold")
    (tmp_path / "exists.jsonl").write_text("")
    with pytest.raises(ValueError, match="never overwritten"):
        SessionRecorder(tmp_path / "exists.jsonl")


@pytest.mark.parametrize(
    "content, match",
    [
        ("not json\n", "not JSON"),
        ('{"type": "step"}\n', "starts with its 'session' line"),
        ('{"type": "session", "format": 99}\n', "format 99"),
        ('{"type": "session", "format": 1}\n{"type": "step", "step": 1, "feedback": 5}\n', "malformed step"),
        ('{"type": "session", "format": 1}\n{"type": "laugh"}\n', "unknown record type"),
        ("", "empty"),
    ],
)
def test_bad_session_files(tmp_path, content, match):
    (tmp_path / "bad.jsonl").write_text(content)
    with pytest.raises(ValueError, match=match):
        load_session(tmp_path / "bad.jsonl")
    with pytest.raises(ValueError, match="no session file"):
        load_session(tmp_path / "missing.jsonl")


# ------------------------------------------------------------------ the server, without a browser


def test_server_rejects_bad_messages_and_training_is_unharmed():
    source = FeedbackSource()
    server = TeachingServer(source)
    for text, why in [
        ("not json", "not JSON"),
        ("[1, 2]", "not a JSON object"),
        ('{"type": "dance"}', "unknown type"),
        ('{"type": "feedback", "value": 2}', "feedback value"),
        ('{"type": "feedback", "value": "good"}', "feedback value"),
        ('{"type": "pace", "steps_per_second": -3}', "steps_per_second"),
        ('{"type": "mode", "mode": 7}', "mode"),
        ('{"type": "shown", "seq": "x"}', "seq"),
    ]:
        reply = server.handle(text, "test")
        assert reply is not None and reply["type"] == "error" and why in reply["message"], (text, reply)
    assert server.handle(None, "test", binary=True)["type"] == "error"
    assert len(server.rejected) == 9 and source.take_presses() == []
    assert server.handle('{"type": "feedback", "value": 1}', "test") is None and len(source.take_presses()) == 1


def test_remote_listening_needs_the_flag_and_a_token():
    with pytest.raises(ValueError, match="allow_remote"):
        TeachingServer(FeedbackSource(), host="0.0.0.0")
    server = TeachingServer(FeedbackSource(), host="0.0.0.0", allow_remote=True)
    assert server.token and f"token={server.token}" in server.url
    loopback = TeachingServer(FeedbackSource())  # a token on loopback too: other web pages reach 127.0.0.1
    assert loopback.token and loopback.token != server.token and f"token={loopback.token}" in loopback.url


def start_stepping(env: HumanTeacher, source: FeedbackSource) -> tuple[threading.Thread, threading.Event]:
    """Step ``env`` (zero actions) in a thread until the returned event is set or the source closes."""
    stop = threading.Event()

    def run() -> None:
        env.reset(seed=0)
        while not stop.is_set() and not source.closed:
            env.step(np.zeros(1, np.float32))

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    return worker, stop


def _websocket_session(server_url: str, token: str | None = None, **kwargs):
    """A websocket client of the page's server (``token``: given in the query; default: the one in ``server_url``)."""
    from websockets.sync.client import connect

    if token is None and "token=" in server_url:
        token = server_url.split("token=")[1]
    address = server_url.replace("http://", "ws://").split("?")[0] + "ws" + (f"?token={token}" if token else "")
    return connect(address, open_timeout=5, **kwargs)


def _next_frame(ws) -> dict:
    """The next frame's status line (the controls messages between frames skipped), its image bytes read too."""
    while True:
        message = json.loads(ws.recv(timeout=20))
        if message["type"] == "frame":
            assert isinstance(ws.recv(timeout=20), bytes)
            return message


def test_websocket_clients_token_disconnects_and_two_pages(tmp_path):
    from urllib.error import HTTPError
    from urllib.request import urlopen

    from websockets.exceptions import InvalidStatus

    source = FeedbackSource(steps_per_second=30)
    server = TeachingServer(source, token="s3cret", hold_grace=1.5)
    url = server.start()
    env = HumanTeacher(Ticker(), source)
    stop = threading.Event()

    def train() -> None:
        env.reset(seed=0)
        while not stop.is_set():
            env.step(np.zeros(1, np.float32))

    worker = threading.Thread(target=train, daemon=True)
    worker.start()
    try:
        with pytest.raises(HTTPError) as page_error:
            urlopen(url.split("?")[0], timeout=5)
        assert page_error.value.code == 403
        assert "teach the robot" in urlopen(url, timeout=5).read().decode()
        with pytest.raises((InvalidStatus, Exception)), _websocket_session(url, "wrong") as ws:
            ws.recv(timeout=2)
        assert any("wrong token" in why for why in server.rejected)
        # (max_queue=None: a client that reads no frames still sees the close handshake at once)
        first = _websocket_session(url, "s3cret", max_queue=None).__enter__()
        second = _websocket_session(url, "s3cret", max_queue=None).__enter__()
        for ws in (first, second):  # both pages get the controls, then frames: a status line, then the JPEG
            assert json.loads(ws.recv(timeout=5))["type"] == "controls"
            assert _next_frame(ws)["step"] >= 0
        first.send(json.dumps({"type": "feedback", "value": 1}))
        second.send(json.dumps({"type": "feedback", "value": -1}))
        first.send("garbage")
        time.sleep(0.3)
        first.send(json.dumps({"type": "mode", "mode": "toggle"}))
        first.send(json.dumps({"type": "toggle", "value": 1}))
        time.sleep(0.3)
        assert source.held == 1
        first.close()  # a page that leaves mid-episode
        time.sleep(0.2)
        assert source.held == 1  # the other page still watches
        second.close()
        time.sleep(0.2)
        assert source.held == 1  # within the grace (a reload)
        time.sleep(2.0)
        assert source.held == 0  # nobody watches: the held value is cleared
        assert worker.is_alive() and env.transitions > 10  # training went on throughout
        assert any("not JSON" in why for why in server.rejected)
        assert env.feedback_given >= 2
    finally:
        stop.set()
        worker.join(timeout=5)
        server.stop()


# ------------------------------------------------------------------ the commands


@pytest.mark.expensive
def test_teach_command_trains_live_and_saves_model_session_and_summary(tmp_path):
    import subprocess
    import sys

    args = [sys.executable, "-m", "sb3_cair.teach", "--env", "RobotPushMulti-v0", "-n", "120", "--steps-per-second", "30",
            "--port", "0", "--seed", "1", "--out", str(tmp_path), "-params", "learning_starts:50", "batch_size:32",
            "policy_kwargs:dict(net_arch=[16, 16])"]  # fmt: skip
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert process.stdout is not None
    first = process.stdout.readline()
    assert first.startswith("Teach at http://127.0.0.1:"), first
    url = first.split()[2]
    with _websocket_session(url) as ws:
        status = _next_frame(ws)  # the robot waits for the person, showing its first frame
        assert status["step"] == 0 and status["started"] is False and status["learning_starts"] == 50
        time.sleep(1.0)
        ws.send(json.dumps({"type": "start"}))
        while _next_frame(ws)["step"] < 20:  # frames (a status line, then the image) of the run
            pass
        for value in (1, -1):
            ws.send(json.dumps({"type": "feedback", "value": value}))
            time.sleep(0.3)
        ws.send("this is not JSON")
    output = process.communicate(timeout=240)[0]
    assert process.returncode == 0, output
    (run_dir,) = tmp_path.iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["steps"] == 120 and summary["presses"] == 2 and summary["feedback_steps"] == 2, summary
    assert summary["learning_starts"] == 50 and summary["updates"] > 0 and summary["steps_per_second_asked"] == 30
    assert summary["presses_about_no_transition"] == 0
    assert summary["over_time"] and all(r["steps_per_second_asked"] == 30 for r in summary["over_time"])
    assert summary["over_time"][-1]["step"] <= 120 and summary["over_time"][-1]["updates_per_step"] is not None
    # Each finished episode, as the page's live view drew it: its end, the ball, the signals credited in it.
    assert len(summary["per_episode"]) == summary["episodes"] >= 1
    first_episode = summary["per_episode"][0]
    assert first_episode["episode"] == 0 and 0 < first_episode["end_step"] <= 120
    assert first_episode["success"] in (0.0, 1.0) and first_episode["ever_at_goal"] in (0.0, 1.0)
    assert sum(e["good"] + e["bad"] for e in summary["per_episode"]) <= summary["feedback_steps"]
    assert summary["no_teacher_reference"].startswith("benchmarks/results/")
    assert (run_dir / "model.zip").exists() and (run_dir / "summary.png").stat().st_size > 1000
    session = load_session(run_dir / "session.jsonl")
    assert len(session.steps) == 120 and [p["value"] for p in session.presses] == [1, -1]
    (start,) = [c for c in session.controls if c["control"] == "start"]
    assert (
        start["step"] <= 1 and min(step["shown_at"] for step in session.steps.values()) >= start["time"]
    )  # (taken at step 1)
    model = CAIR.load(run_dir / "model")
    assert model.num_timesteps == 120


def test_live_sessions_render_every_robot_push_multi_id_small_and_other_envs_as_they_are():
    from sb3_cair.teach import live_frame_size

    for env_id in ("RobotPushMulti-v0", "RobotPushMultiReach-v0", "RobotPushMultiReachDiscrete-v0"):
        assert live_frame_size(env_id) == 320
    assert live_frame_size("BipedalWalker-v3") is None


def test_teach_refuses_a_remote_host_in_one_line_before_anything_is_written(tmp_path):
    import subprocess
    import sys

    refusals = [
        ("RobotPushMulti-v0", ["--host", "0.0.0.0"], "--listen-anywhere"),
        ("RobotPushMulti-v0", ["--window", "0.5", "0.2"], "0 <= LO < HI"),
        ("RobotPushMulti-v0", ["--frame-size", "10"], "64 to 2048"),
        ("BipedalWalker-v3", ["--frame-size", "320"], "does not take a frame size"),  # found once the env is made
    ]
    for env_id, extra, said in refusals:
        args = [sys.executable, "-m", "sb3_cair.teach", "--env", env_id, "--out", str(tmp_path / "runs"), *extra]
        result = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert result.returncode == 1 and result.stdout == "", result
        assert result.stderr.count("\n") == 1 and said in result.stderr and "Traceback" not in result.stderr
        assert not (tmp_path / "runs").exists()
    # The check runs before the learners (PyTorch, SB3) are imported.
    probe = "import sys, sb3_cair.teach; print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120).stdout.split() == [
        "False",
        "False",
    ]


def test_teach_live_settings_a_short_session_learns_and_the_window_fits_the_horizon():
    from sb3_cair import teach

    cair = teach.live_settings("cair", {"learning_starts": 1000}, set(), (0.1, 0.8))
    assert cair == {"learning_starts": teach.LIVE_LEARNING_STARTS}  # 0.8 s at 60 steps/s fits the default 100
    assert teach.live_settings("cair", {"learning_starts": 1000}, {"learning_starts"}, (0.1, 0.8)) == {}
    assert teach.live_settings("cair", {"learning_starts": 50}, set(), (0.1, 0.8)) == {}
    wide = teach.live_settings("dqn_tamer", {"learning_starts": 100}, set(), (0.2, 4.0))
    assert wide == {"feedback_horizon": 242, "h_from_start": True}  # 4 s back at the fastest pace, 60 steps/s
    assert teach.live_settings("deep_tamer", {"h_from_start": False}, {"h_from_start"}, (0.1, 0.8)) == {}
    assert teach.short_session_warning(600, 1000) is not None and "no update" in teach.short_session_warning(600, 1000)
    assert teach.short_session_warning(1001, 1000) is None
    reach = teach.task_line("RobotPushMultiReach-v0")
    assert "four corner goals" in reach and "ends" in reach
    assert "walk" in teach.task_line("BipedalWalker-v3") and teach.task_line("Pendulum-v1").startswith("Pendulum-v1")


@pytest.mark.parametrize("live", [False, True])
def test_a_wide_window_at_a_fast_pace_needs_the_live_horizon(tmp_path, live):
    from sb3_cair import teach

    window = (0.2, 4.0)
    clock = FakeClock()
    source = FeedbackSource(steps_per_second=30, clock=clock)
    env = HumanTeacher(ScriptedPerson(Ticker(), source, {150: ("press", 1)}), source, window=window, sleep=clock.sleep)
    settings = teach.live_settings("cair", {}, {"learning_starts"}, window) if live else {}
    model = CAIR("MlpPolicy", env, learning_starts=20, batch_size=8, policy_kwargs=TINY, seed=0, **settings)
    if not live:  # the default horizon (100 transitions) is shorter than 4 s at 30 steps/s: the press is refused
        with pytest.raises(ValueError, match="feedback_horizon"):
            model.learn(160)
        return
    model.learn(160)
    assert settings == {"feedback_horizon": 242} and model.teach_buffer.size() > 100  # 0.2-4 s back: ~114 steps


@pytest.mark.expensive
def test_record_video_writes_a_video_of_a_trained_agent(tmp_path):
    import subprocess
    import sys

    train = [sys.executable, "-m", "sb3_cair.train", "--algo", "cair", "--env", "RobotPushMulti-v0", "-n", "200", "-f",
             "logs", "-params", "learning_starts:100", "batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])"]  # fmt: skip
    subprocess.run(train, cwd=tmp_path, check=True, capture_output=True, timeout=300)
    record = [sys.executable, "-m", "sb3_cair.record_video", "--algo", "cair", "--env", "RobotPushMulti-v0", "-f", "logs",
              "-n", "50", "-o", "videos"]  # fmt: skip
    result = subprocess.run(record, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert video.stat().st_size > 5000


def _strict_json(text: str) -> dict:
    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.expensive
@pytest.mark.parametrize("env_id, signal_name", [("RobotPushMulti-v0", "SIGTERM"), ("BipedalWalker-v3", "SIGHUP")])
def test_a_session_killed_by_sigterm_or_sighup_saves_model_session_and_summary(tmp_path, env_id, signal_name):
    import signal
    import subprocess
    import sys

    args = [sys.executable, "-m", "sb3_cair.teach", "--env", env_id, "-n", "100000", "--steps-per-second", "30",
            "--start-now", "--port", "0", "--seed", "1", "--out", str(tmp_path), "-params", "learning_starts:50",
            "batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])"]  # fmt: skip
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert process.stdout is not None
    first = process.stdout.readline()
    assert first.startswith("Teach at http://127.0.0.1:"), first
    time.sleep(6)  # past learning_starts at 30 steps/s
    process.send_signal(getattr(signal, signal_name))
    output = process.communicate(timeout=120)[0]
    assert process.returncode == 0, output
    (run_dir,) = tmp_path.iterdir()
    summary = _strict_json((run_dir / "summary.json").read_text())  # no NaN (BipedalWalker-v3 has no success)
    assert summary["interrupted"] and summary["ended_by"] == signal_name and summary["steps"] > 50, summary
    model = CAIR.load(run_dir / "model")
    assert model.num_timesteps == summary["steps"]
    assert len(load_session(run_dir / "session.jsonl").steps) >= summary["steps"] - 1
    assert (run_dir / "summary.png").stat().st_size > 1000


def test_a_stop_signal_that_c_code_reports_as_its_own_error_still_ends_the_session_by_that_signal():
    import signal

    import pygame

    from sb3_cair.teach import StopSignals

    class Point:  # a signal arriving while pygame reads a point: its handler raises inside pygame's C code
        def __len__(self) -> int:
            return 2

        def __getitem__(self, i: int) -> float:
            signal.raise_signal(signal.SIGTERM)
            return 0.0

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Exception) as caught, StopSignals() as ending:
        pygame.draw.aaline(pygame.Surface((4, 4)), (255, 255, 255), (0, 0), Point())
    assert signal.getsignal(signal.SIGTERM) is before  # the handlers before are back
    assert ending.ended(caught.value) == "SIGTERM", caught.value
    assert StopSignals().ended(TypeError("a bug of the program's own")) is None  # no signal: the error is raised
    assert StopSignals().ended(KeyboardInterrupt()) == "SIGINT"


def test_the_summary_figure_draws_the_tasks_own_measure_and_no_empty_panel(tmp_path):
    from PIL import Image

    from sb3_cair.human.progress import no_teacher_reference
    from sb3_cair.teach import rolling_mean, summary_figure

    np.testing.assert_allclose(rolling_mean([1.0, 0.0, np.nan, 1.0], window=2), [1.0, 0.5, 0.0, 1.0])
    episodes = 12
    base = {"step": list(range(1, 1201)), "episode_end_step": [100 * (i + 1) for i in range(episodes)],
            "episode_return": [-100.0] * episodes, "presses": [(50, 1, "press"), (150, -1, "press"), (420, 1, "toggle")],
            "holds": [(420, 600, 1)], "controls": [(300, "pause"), (300, "resume"), (700, "pause"), (760, "resume"),
                                                   (900, "stop_teaching")]}  # fmt: skip
    robot = {
        **base,
        "trust": [0.01] * 1200,
        "episode_success": [0.0, 1.0] * 6,
        "episode_ever_at_goal": [0.0, 1.0] * 6,
        "episode_ball_off_table": [1.0, 0.0] * 6,
    }
    walker = {**base, "trust": [float("nan")] * 1200, "episode_success": [float("nan")] * episodes}
    summary_figure(robot, tmp_path / "robot.png", reference=no_teacher_reference("RobotPushMultiReach-v0"))
    summary_figure(walker, tmp_path / "walker.png")  # no trust recorded, no success: two panels, not four
    with Image.open(tmp_path / "robot.png") as robot_png, Image.open(tmp_path / "walker.png") as walker_png:
        assert robot_png.size[1] == 750 and walker_png.size[1] == 500
    silent = {**walker, "presses": [], "holds": []}  # nobody pressed: no presses panel
    summary_figure(silent, tmp_path / "silent.png", reference=no_teacher_reference("BipedalWalker-v3"))
    with Image.open(tmp_path / "silent.png") as silent_png:
        assert silent_png.size[1] == 250


def test_a_session_records_which_episodes_envs_actor_acted_alone_and_no_trust_in_them(tmp_path):
    from sb3_cair.human.progress import new_history, session_tracker
    from sb3_cair.teach import live_status, summary_figure

    clock = FakeClock()
    source = FeedbackSource(steps_per_second=10, clock=clock)
    holder: dict = {}

    def status() -> dict:
        return live_status(holder["model"], None, 20)

    env = HumanTeacher(Ticker(), source, status=status, sleep=clock.sleep)
    model = CAIR("MlpPolicy", env, learning_starts=20, batch_size=8, policy_kwargs=TINY, seed=0, env_episode_share=0.5)
    holder["model"] = model
    assert status()["env_episode_share"] == 0.5 and status()["env_alone"] in (True, False)
    history = new_history()
    model.learn(12 * 8, callback=session_tracker(history, status, source, env, model.feedback_key))
    rng = np.random.default_rng(0)  # the draws of Env's episodes (CAIR's EnvEpisodes, seeded with the model)
    drawn = [bool(rng.random(1)[0] < 0.5), *(bool(rng.random() < 0.5) for _ in range(7))]
    assert history["episode_env_alone"] == drawn and 0 < sum(drawn) < 8, drawn
    assert [e["env_alone"] for e in history["episodes"]] == drawn
    trust = np.asarray(history["trust"]).reshape(8, 12)  # Ticker: 12-step episodes
    for episode in range(2, 8):  # (learning starts at step 20: the policy acts from the third episode)
        assert np.isnan(trust[episode]).all() == drawn[episode] and np.isfinite(trust[episode]).all() != drawn[episode]
    inline = CAIR("MlpPolicy", Ticker(), policy_kwargs=TINY, seed=0)
    assert live_status(inline, None, 20)["env_alone"] is None  # (the paper's CAIR: the blend acts in every episode)
    history.update(presses=[], holds=[], controls=[])
    summary_figure(history, tmp_path / "summary.png")  # Env's episodes as spans on the return's panel
    assert (tmp_path / "summary.png").stat().st_size > 1000


def test_episode_records_are_json_and_the_no_teacher_reference_covers_every_task_id():
    from sb3_cair.human.progress import episode_record, no_teacher_reference, reference_at

    info = {"episode": {"r": -12.5, "l": 100}, "is_success": 1.0, "ever_at_goal": True, "ball_off_table": float("nan")}
    record = episode_record(3, 400, info, good=2, bad=1, trust=float("nan"))
    assert record == {"episode": 3, "end_step": 400, "return": -12.5, "length": 100, "success": 1.0, "good": 2,
                      "bad": 1, "trust": None, "ever_at_goal": 1.0, "ball_off_table": None}  # fmt: skip
    assert "ever_at_goal" not in episode_record(0, 1, {"episode": {"r": 3.0, "l": 1}})  # (BipedalWalker-v3: no ball)
    assert episode_record(3, 400, info, env_alone=True)["env_alone"] is True  # (only where the learner has such episodes)
    json.dumps(record, allow_nan=False)
    walker = no_teacher_reference("BipedalWalker-v3")
    assert walker["measure"] == "return" and walker["steps"] == sorted(walker["steps"])
    assert all(lo <= m <= hi for lo, m, hi in zip(walker["low"], walker["mean"], walker["high"], strict=True))
    for env_id in ("RobotPushMulti-v0", "RobotPushMultiGoal-v0", "RobotPushMultiReach-v0", "RobotPushMultiReachGoal-v0",
                   "RobotPushMultiDiscrete-v0"):  # fmt: skip
        reference = no_teacher_reference(env_id)
        assert reference["measure"] == "success" and reference["env_id"] == env_id
        assert all(0.0 <= v <= 1.0 for v in reference["mean"])
    goal, reach = no_teacher_reference("RobotPushMultiReachGoal-v0"), no_teacher_reference("RobotPushMultiReach-v0")
    assert goal["steps"] == reach["steps"] and goal["mean"] == reach["mean"]
    assert no_teacher_reference("CartPole-v1") is None
    first, second = walker["steps"][:2]
    assert reference_at(walker, first) == walker["mean"][0] and reference_at(walker, first - 1) is None
    middle = reference_at(walker, (first + second) // 2)
    assert min(walker["mean"][:2]) <= middle <= max(walker["mean"][:2])
    assert reference_at(None, 10) is None and reference_at(walker, walker["steps"][-1] + 1) is None


def test_a_session_is_either_new_or_resumed_and_a_resumed_one_keeps_its_settings(tmp_path):
    from sb3_cair import teach
    from sb3_cair.human.resume import resume_point

    walker = ["--env", "BipedalWalker-v3"]
    for argv, message in (([], "give --env ENV_ID for a new session, or --resume RUN_DIR"),
                          ([*walker, "--resume", "x"], "give --env ENV_ID"),
                          (["--resume", "x", "-params", "batch_size:8"], "-params and -conf do not apply"),
                          ([*walker, "--checkpoint-every", "-1"], "--checkpoint-every takes 0")):  # fmt: skip
        with pytest.raises(SystemExit) as refused:
            teach.parse_args(argv)
        assert message in str(refused.value)
    with pytest.raises(ValueError, match="not a teaching session's folder"):
        resume_point(tmp_path)
    (tmp_path / "session.jsonl").write_text(json.dumps({"type": "session", "format": 2, "env_id": "Ticker"}) + "\n")
    with pytest.raises(ValueError, match="has no checkpoint: the session ended before its first one"):
        resume_point(tmp_path)


@pytest.mark.expensive
def test_a_session_killed_outright_goes_on_from_its_checkpoint_and_keeps_its_recording(tmp_path):
    import signal
    import subprocess
    import sys

    args = [sys.executable, "-m", "sb3_cair.teach", "--env", "RobotPushMulti-v0", "-n", "600", "--steps-per-second", "40",
            "--start-now", "--port", "0", "--seed", "1", "--out", str(tmp_path), "--checkpoint-every", "200", "-params",
            "learning_starts:50", "batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])"]  # fmt: skip
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 180
    manifest = None
    while time.monotonic() < deadline and process.poll() is None:
        found = list(tmp_path.glob("*/checkpoints/live_latest.json"))
        if found and json.loads(found[0].read_text())["num_timesteps"] >= 200:
            manifest = found[0]
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)  # nothing is handled: as a crash, or a machine gone
    process.wait(timeout=30)
    assert manifest is not None, "no checkpoint within 180 s"
    run_dir = manifest.parents[1]
    assert not (run_dir / "summary.json").exists() and not (run_dir / "model.zip").exists()
    checkpoint_step = json.loads(manifest.read_text())["num_timesteps"]
    first_file = (run_dir / "session.jsonl").read_bytes()
    first = load_session(run_dir / "session.jsonl")
    assert max(first.steps) >= checkpoint_step

    resume = [sys.executable, "-m", "sb3_cair.teach", "--resume", str(run_dir), "--start-now", "--port", "0",
              "--steps-per-second", "40"]  # fmt: skip
    result = subprocess.run(resume, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert f"Resuming {run_dir} from its checkpoint at step {checkpoint_step} (of 600)" in result.stdout
    summary = _strict_json((run_dir / "summary.json").read_text())
    assert summary["steps"] == 600 and summary["ended_by"] == "the run's -n steps", summary
    assert [(s["session"], s["from_step"]) for s in summary["sittings"]] == [("session.jsonl", 0),
                                                                             ("session-2.jsonl", checkpoint_step)]  # fmt: skip
    assert (run_dir / "session.jsonl").read_bytes() == first_file  # the first sitting's recording, untouched
    second = load_session(run_dir / "session-2.jsonl")
    assert second.header["resumes_from"] == checkpoint_step and second.header["env_id"] == "RobotPushMulti-v0"
    assert min(second.steps) == checkpoint_step + 1 and max(second.steps) == 600
    ends = [e["end_step"] for e in summary["per_episode"]]
    assert ends == sorted(set(ends)) and ends[-1] == 600 and any(end <= checkpoint_step for end in ends)
    model = CAIR.load(run_dir / "model")
    assert model.num_timesteps == 600 and model.learning_starts == 50 and model.batch_size == 32
    assert model.gradient_steps == 1  # the checkpoint held the entry's, not the learner thread's 0 (as_saved)
    assert json.loads(manifest.read_text())["num_timesteps"] == 600  # one more at the end: an ended session goes on too
    kept = sorted(p.name for p in manifest.parent.iterdir())  # the latest only, its buffers' filled rows only
    assert kept == ["history.json", "live_600_steps.zip", "live_latest.json", "live_replay_buffer_600_steps.pkl"], kept
    assert (manifest.parent / "live_replay_buffer_600_steps.pkl").stat().st_size < 5_000_000
    assert (run_dir / "summary.png").stat().st_size > 1000
    again = subprocess.run(resume, capture_output=True, text=True, timeout=300)
    assert again.returncode != 0 and "has made 600 of its 600 steps: give -n with a larger total" in again.stderr
