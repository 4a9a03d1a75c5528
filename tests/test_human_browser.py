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
from tests.test_human import TINY, Ticker, expected_credit, start_stepping, transition_of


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
            page.wait_for_function("() => window.teachingPage.frames > 10", timeout=20_000)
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
            page.wait_for_function("() => window.teachingPage.lastStatus && window.teachingPage.lastStatus.held === 1")
            held_from = env.transitions
            page.wait_for_timeout(1000)
            assert source.held == 1 and page.inner_text("#held") == "good" and env.transitions - held_from >= 10
            page.keyboard.press("c")
            page.wait_for_function("() => window.teachingPage.lastStatus.held === 0")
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


ATTACKER_PAGE = """<!doctype html><html><body><script>
window.result = {ws: "pending", read: "pending"};
const ws = new WebSocket("ws://127.0.0.1:%(port)d%(base)s/ws");
ws.onopen = () => { window.result.ws = "open"; ws.send(JSON.stringify({type: "stop_teaching"})); };
ws.onerror = () => { window.result.ws = "refused"; };
fetch("http://127.0.0.1:%(port)d%(base)s/", {credentials: "include"})
  .then((r) => r.text()).then(() => { window.result.read = "read"; }, () => { window.result.read = "blocked"; });
</script></body></html>"""


def _serve_attacker(port: int, base: str):
    """Another web page in the same browser: same host (127.0.0.1, so the same site for cookies), another port; it
    knows the session's path (the worst case) but not its token. ``server.cookies`` keeps the Cookie header of each
    request it gets."""
    import http.server

    body = (ATTACKER_PAGE % {"port": port, "base": base}).encode()
    cookies: list[str] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            cookies.append(self.headers.get("Cookie", ""))
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.cookies = cookies  # type: ignore[attr-defined]
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


@pytest.mark.expensive
def test_the_page_follows_the_server_survives_reloads_and_drops_and_other_pages_cannot_drive_it(tmp_path):
    from playwright.sync_api import sync_playwright

    source = FeedbackSource(steps_per_second=20)
    recorder = SessionRecorder(tmp_path / "session.jsonl", clock_start=source.clock(), env_id="Ticker")
    env = HumanTeacher(Ticker(), source, recorder=recorder)
    server = TeachingServer(source, task="Ticker: press good when the number goes up.")
    url = server.start()
    worker, stop = start_stepping(env, source)
    attacker = _serve_attacker(server.port, server.base)
    replacement = None
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
            context = browser.new_context()
            page = context.new_page()
            page.on("dialog", lambda dialog: dialog.accept())
            page.goto(url)
            page.wait_for_function("() => window.teachingPage.frames > 3", timeout=20_000)
            # The token left the address bar, and the page's scripts cannot read the cookie that replaced it.
            assert "token" not in page.url and page.evaluate("document.cookie") == ""
            assert page.inner_text("#task").startswith("Ticker: press good")

            # Another web page in the same browser can neither drive the session nor read the page.
            other = context.new_page()
            other.goto(f"http://127.0.0.1:{attacker.server_address[1]}/")
            other.wait_for_function("() => window.result.ws !== 'pending' && window.result.read !== 'pending'", timeout=10_000)
            assert other.evaluate("window.result") == {"ws": "refused", "read": "blocked"}
            # and the session's cookie never reached that other server (cookies ignore ports; its path does not)
            assert attacker.cookies and not any(server.token in sent for sent in attacker.cookies)
            assert source.teaching and any("foreign Origin" in why for why in server.rejected)
            other.close()

            # Toggle mode with "good" held, then a reload: the page shows what the server holds, and c clears it.
            page.keyboard.press("t")
            page.wait_for_function("() => window.teachingPage.controls.mode === 'toggle'")
            page.keyboard.press("k")
            page.wait_for_function("() => window.teachingPage.controls.held === 1")
            page.reload()
            page.wait_for_function("() => window.teachingPage.controls !== null && window.teachingPage.frames > 0")
            assert page.is_checked("#toggle-mode") and page.inner_text("#held") == "good" and source.held == 1
            page.keyboard.press("c")
            page.wait_for_function("() => window.teachingPage.controls.held === 0")
            assert source.held == 0
            page.keyboard.press("t")
            page.wait_for_function("() => window.teachingPage.controls.mode === 'press'")

            # Paused, with another pace, then a reload: the page says "paused", shows the pace, and space resumes.
            source.set_pace(17)
            page.keyboard.press(" ")
            page.wait_for_function("() => window.teachingPage.controls.paused === true")
            page.reload()
            page.wait_for_function("() => window.teachingPage.controls !== null")
            assert "paused" in page.inner_text("#banner") and page.inner_text("#pace-value") == "17"
            page.keyboard.press(" ")
            page.wait_for_function("() => window.teachingPage.controls.paused === false")
            assert not source.paused and not page.is_visible("#banner")

            # The pace moves a notch a press of a button or a key; a click on its value changes nothing. The keys give
            # feedback whatever has the focus, and the pace stays.
            page.click("#pace-value")
            page.click("#slower")
            page.wait_for_function("() => window.teachingPage.controls.steps_per_second === 15")
            page.focus("#faster")
            for key in ("k", "ArrowUp", "j", "ArrowDown"):
                page.keyboard.press(key)
            page.keyboard.press("-")
            page.wait_for_function("() => window.teachingPage.controls.steps_per_second === 12")
            page.focus("#pause")
            page.keyboard.press("k")
            page.wait_for_function("() => window.teachingPage.sent() === 5")  # (counted since the last reload)
            assert source.pace == 12 and not source.paused
            # Keeping the updates instead of the pace: the box sends it, the page shows what the server holds.
            page.click("#hold-updates")
            page.wait_for_function("() => window.teachingPage.controls.hold === 'updates'")
            assert source.hold == "updates" and page.is_checked("#hold-updates")
            page.click("#hold-updates")
            page.wait_for_function("() => window.teachingPage.controls.hold === 'pace'")

            # The connection drops (the server restarts on its port): the page reconnects with its cookie.
            server.stop()
            page.wait_for_function("() => document.getElementById('conn').textContent.startsWith('disconnected')")
            replacement = TeachingServer(source, port=server.port, token=server.token, task=server.task)
            replacement.start()
            page.wait_for_function("() => window.teachingPage.connections >= 2", timeout=20_000)
            frames = page.evaluate("window.teachingPage.frames")
            page.wait_for_function(f"() => window.teachingPage.frames > {frames + 3}")

            # Stop teaching greys the feedback buttons; the end of the run is said on the page.
            page.click("#stop")
            page.wait_for_function("() => window.teachingPage.controls.teaching === false")
            assert page.is_disabled("#good") and page.is_disabled("#bad") and not page.is_disabled("#pause")
            source.close()
            page.wait_for_function("() => document.getElementById('banner').textContent.includes('ended')")
            page.wait_for_timeout(1500)
            assert page.inner_text("#conn").startswith("closed") and page.evaluate("window.teachingPage.connections") == 2
            browser.close()
    finally:
        stop.set()
        source.close()
        worker.join(timeout=10)
        for running in (server, replacement):
            if running is not None:
                running.stop()
        attacker.shutdown()
        env.close()
        recorder.close()
    session = load_session(tmp_path / "session.jsonl")
    # k in toggle mode, c; then the five keys pressed with a pace button and the pause button focused (one page).
    assert [(p["mode"], p["value"]) for p in session.presses] == [("toggle", 1), ("toggle", 0)] + [
        ("press", v) for v in (1, 1, -1, -1, 1)
    ]
    assert len({p["client"] for p in session.presses[2:]}) == 1  # the reloaded page
    controls = [(c["control"], c["value"]) for c in session.controls]
    assert controls == [("mode", "toggle"), ("mode", "press"), ("pace", 17.0), ("pause", None), ("resume", None),
                        ("pace", 15.0), ("pace", 12.0), ("hold", "updates"), ("hold", "pace"),
                        ("stop_teaching", None)]  # fmt: skip


@pytest.mark.expensive
def test_the_robot_waits_for_the_start_a_second_page_only_watches_and_caps_lock_keeps_the_keys(tmp_path):
    from playwright.sync_api import sync_playwright

    source = FeedbackSource(steps_per_second=20, wait_for_start=True)
    recorder = SessionRecorder(tmp_path / "session.jsonl", clock_start=source.clock(), env_id="Ticker")
    learning = {"updates_per_step": 0.4, "updates_per_step_asked": 1.0, "learning_starts": 30}  # a learner behind
    env = HumanTeacher(Ticker(), source, recorder=recorder, status=lambda: learning)
    server = TeachingServer(source, single_teacher=True, saved_to="teach_runs/Ticker_now")
    url = server.start()
    worker, stop = start_stepping(env, source)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
            first = browser.new_context().new_page()  # two browsers, as two people with the printed address
            first.goto(url)
            # The robot waits for the person, showing its first frame, until they press start (space).
            first.wait_for_function("() => window.teachingPage.frames >= 1 && window.teachingPage.controls", timeout=20_000)
            first.wait_for_timeout(800)
            assert first.inner_text("#step") == "0" and "waits for you" in first.inner_text("#banner")
            assert first.inner_text("#updates") == "learning starts at step 30"
            assert first.inner_text("#pause").startswith("start") and env.transitions == 0
            first.keyboard.press(" ")
            first.wait_for_function("() => window.teachingPage.pages && window.teachingPage.frames > 2", timeout=20_000)
            assert source.started and not source.paused and env.transitions > 0
            first.wait_for_function("() => window.teachingPage.lastStatus.step >= 30")
            first.wait_for_timeout(200)
            behind = "0.40 of 1.00 asked: learning falls behind, slow the pace or keep the updates"
            assert first.inner_text("#updates") == behind
            assert "behind" in first.get_attribute("#updates", "class")
            assert first.is_hidden("#acting-row")  # a learner without episodes of Env's actor alone: no such row
            learning.update(env_alone=True, env_episode_share=0.25, trust=None)  # CAIR, in an episode of Env's own
            first.wait_for_function("() => window.teachingPage.lastStatus.env_alone === true")
            first.wait_for_timeout(200)
            assert first.is_visible("#acting-row") and first.inner_text("#trust") == "- (the robot acts alone)"
            assert first.inner_text("#acting") == (
                "the robot alone, on the reward's learning (25% of the episodes); your signals still teach it"
            )
            learning.update(env_alone=False, trust=0.3)
            first.wait_for_function("() => window.teachingPage.lastStatus.env_alone === false")
            first.wait_for_timeout(200)
            assert first.inner_text("#trust") == "0.300"
            assert first.inner_text("#acting") == "your teaching with the reward's learning (trust above)"
            second = browser.new_context().new_page()
            second.goto(url)
            second.wait_for_function("() => window.teachingPage.pages && window.teachingPage.frames > 2", timeout=20_000)
            first.wait_for_function("() => window.teachingPage.pages.open === 2")
            assert first.inner_text("#pages") == "2 (this one teaches)"
            assert second.inner_text("#pages") == "2 (another teaches)" and "watching" in second.inner_text("#banner")
            assert second.is_disabled("#good") and second.is_disabled("#pause") and not first.is_disabled("#good")
            second.keyboard.press("k")
            second.wait_for_timeout(300)
            for key in ("K", "J"):  # what the keys give with Caps Lock on
                first.keyboard.press(key)
                first.wait_for_timeout(300)
            first.wait_for_function("() => window.teachingPage.sent() === 2")
            assert second.evaluate("window.teachingPage.sent()") == 0
            assert not any("this page watches" in why for why in server.rejected)  # the page did not even send
            second.close()
            first.wait_for_function("() => window.teachingPage.pages.open === 1")
            assert first.inner_text("#pages") == "1" and first.inner_text("#sent") == "2"
            first.reload()  # the count is the server's: a reload shows what was taken, and the page teaches again
            first.wait_for_function("() => window.teachingPage.pages && window.teachingPage.controls")
            assert first.inner_text("#sent") == "2" and first.evaluate("window.teachingPage.pages.role") == "teach"
            source.close()
            first.wait_for_function("() => document.getElementById('banner').textContent.includes('teach_runs/Ticker_now')")
            browser.close()
    finally:
        stop.set()
        worker.join(timeout=20)
        server.stop()
        env.close()
        recorder.close()
    presses = load_session(tmp_path / "session.jsonl").presses
    assert [p["value"] for p in presses] == [1, -1] and len({p["client"] for p in presses}) == 1  # the first page's


# Count the canvas's pixels of the live view's colours: the episodes' orange and the reference's grey.
COLOURED_PIXELS = """() => {
  const c = document.getElementById("chart"), d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let orange = 0, grey = 0;
  for (let i = 0; i < d.length; i += 4) {
    const [r, g, b] = [d[i], d[i + 1], d[i + 2]];
    if (r > 200 && g > 120 && g < 190 && b < 60) { orange += 1; }
    if (r > 170 && Math.abs(r - g) < 6 && Math.abs(g - b) < 6) { grey += 1; }
  }
  return {orange, grey};
}"""


@pytest.mark.parametrize("env_id", ["RobotPushMultiReach-v0", "BipedalWalker-v3"])
def test_the_live_view_draws_each_episode_its_mean_and_the_same_entry_without_a_teacher(tmp_path, env_id):
    from playwright.sync_api import sync_playwright

    from sb3_cair.human.progress import episode_record, no_teacher_reference

    ball = env_id.startswith("RobotPushMulti")
    source = FeedbackSource(steps_per_second=20)
    env = HumanTeacher(Ticker(), source)
    reference = no_teacher_reference(env_id)
    server = TeachingServer(source, reference=reference)
    url = server.start()
    worker, stop = start_stepping(env, source)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_path(), args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1100, "height": 900})
            page.goto(url)
            page.wait_for_function("() => window.teachingPage.frames > 2 && window.teachingPage.reference", timeout=20_000)
            assert page.inner_text("#last-episode") == "-" and page.evaluate(COLOURED_PIXELS)["orange"] == 0
            assert f"Dashed: {reference['label']}, at the same step count" in page.inner_text("#reference-legend")
            for i in range(12):  # what the command adds at each episode's end
                info = {"episode": {"r": -100.0 + 20 * i, "l": 500}, "is_success": float(i % 3 == 0)}
                if ball:
                    info.update(ever_at_goal=i % 3 == 0, ball_off_table=i % 4 == 1)
                source.add_episode(
                    episode_record(i, 500 * (i + 1), info, good=i, bad=1, trust=0.01, env_alone=i % 3 == 1)
                )  # (4 of them Env's actor's alone)
            page.wait_for_function("() => window.teachingPage.episodes === 12")
            last = "ball never at a goal" if ball else "return 120.0"  # (episode 11: no goal, on the table)
            assert page.inner_text("#last-episode") == f"{last}; good 11, bad 1 steps"
            assert "(12 so far)" in page.inner_text("#chart-legend")
            assert "Hollow: the 4 episodes the robot acted alone." in page.inner_text("#chart-legend")
            assert ("success (1: the ball reached a goal)" if ball else "one episode's return") in page.inner_text(
                "#chart-legend"
            )
            drawn = page.evaluate(COLOURED_PIXELS)
            assert drawn["orange"] > 100 and drawn["grey"] > 30, drawn
            page.screenshot(path=str(tmp_path / "live_view.png"), full_page=True)
            page.reload()  # the episodes come again, once
            page.wait_for_function("() => window.teachingPage.episodes === 12 && window.teachingPage.frames > 2")
            page.wait_for_timeout(600)
            assert page.evaluate("window.teachingPage.episodes") == 12
            browser.close()
    finally:
        stop.set()
        worker.join(timeout=20)
        server.stop()
        env.close()
    assert (tmp_path / "live_view.png").stat().st_size > 10_000
