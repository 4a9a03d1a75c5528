"""The teaching page in a real headless browser (Debian's chromium driven by Playwright), with CAIR learning live."""

from __future__ import annotations

import shutil
import threading

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from sb3_cair import CAIR
from sb3_cair.human import FeedbackSource, HumanTeacher, SessionRecorder, load_session
from sb3_cair.human.server import TeachingServer
from tests.test_human import TINY, Ticker, expected_credit, transition_of


class UntilSet(BaseCallback):
    def __init__(self, event: threading.Event):
        super().__init__()
        self.event = event

    def _on_step(self) -> bool:
        return not self.event.is_set()


def chromium_path() -> str:
    path = shutil.which("chromium")
    if path is None:
        raise RuntimeError("These tests need Debian's chromium: apt-get install -y chromium (.ci/run installs it).")
    return path


@pytest.mark.expensive
def test_page_shows_frames_and_presses_land_on_the_transitions_the_credit_rule_names(tmp_path):
    from playwright.sync_api import sync_playwright

    source = FeedbackSource(steps_per_second=20)
    recorder = SessionRecorder(tmp_path / "session.jsonl", clock_start=source.clock(), env_id="Ticker")
    env = HumanTeacher(Ticker(), source, recorder=recorder, status=lambda: {"trust": 0.25})
    model = CAIR("MlpPolicy", env, learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0)
    server = TeachingServer(source)
    url = server.start()
    stop = threading.Event()
    worker = threading.Thread(target=lambda: model.learn(100_000, callback=UntilSet(stop)), daemon=True)
    worker.start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
            page = browser.new_page()
            page.goto(url)
            page.wait_for_function("window.teachingPage.frames > 10", timeout=20_000)
            assert int(page.inner_text("#step")) > 0 and page.inner_text("#trust") == "0.250"
            assert page.inner_text("#conn") == "connected"
            for action in ("k", "ArrowDown", "#good", "#bad", "ArrowUp", "j"):
                if action.startswith("#"):
                    page.click(action)
                else:
                    page.keyboard.press(action)
                page.wait_for_timeout(300)
            # Toggle mode: the value is held, and heard on every step, until cleared.
            page.keyboard.press("t")
            page.wait_for_timeout(200)
            page.keyboard.press("k")
            page.wait_for_function("window.teachingPage.lastStatus && window.teachingPage.lastStatus.held === 1")
            held_from = env.transitions
            page.wait_for_timeout(1000)
            assert source.held == 1 and page.inner_text("#held") == "good" and env.transitions - held_from >= 10
            page.keyboard.press("c")
            page.wait_for_function("window.teachingPage.lastStatus.held === 0")
            page.keyboard.press("t")
            page.wait_for_timeout(1000)  # every press's window has passed
            sent = page.evaluate("window.teachingPage.sent()")
            frames = page.evaluate("window.teachingPage.frames")
            browser.close()
    finally:
        stop.set()
        worker.join(timeout=20)
        server.stop()
        recorder.close()
    assert not worker.is_alive() and frames > 30 and len(source.frame_latencies) > 30

    session = load_session(tmp_path / "session.jsonl")
    presses = [(p["mode"], p["value"]) for p in session.presses]
    assert presses == [("press", v) for v in (1, -1, 1, -1, 1, -1)] + [("toggle", 1), ("toggle", 0)] and sent == 8
    assert not session.dropped
    # Every press reached the learner once, on the step after it arrived; toggled steps carry the held value.
    press_steps = [s for s in session.feedback_steps if s["press_time"] is not None]
    assert [s["feedback"] for s in press_steps] == [1, -1, 1, -1, 1, -1]
    toggled = [s for s in session.feedback_steps if s["press_time"] is None]
    assert len(toggled) >= 10 and {s["feedback"] for s in toggled} == {1}
    assert [s["step"] for s in toggled] == list(range(toggled[0]["step"], toggled[-1]["step"] + 1))
    # Teach's buffer holds exactly the transitions the credit rule names, computed here from the recorded times.
    expected: dict[tuple[int, int], int] = {}
    for step in session.feedback_steps:
        credited = {step["step"]: 1.0} if step["press_time"] is None else expected_credit(session, step["press_time"])
        for transition in credited:
            expected[(transition, step["feedback"])] = expected.get((transition, step["feedback"]), 0) + 1
    n = model.teach_buffer.size()
    got: dict[tuple[int, int], int] = {}
    for row, reward in zip(model.teach_buffer.observations[:n, 0], model.teach_buffer.rewards[:n, 0], strict=True):
        got[(transition_of(row), int(reward))] = got.get((transition_of(row), int(reward)), 0) + 1
    assert got == expected and sum(expected.values()) == n
    assert np.all(np.isfinite(list(source.frame_latencies)))
