"""The teaching page's server without a browser: who may talk to it, what it refuses, what it tells a page."""

from __future__ import annotations

import http.client
import json
import threading
import time

import numpy as np
import pytest

from sb3_cair.human import FeedbackSource, HumanTeacher, SessionRecorder, load_session
from sb3_cair.human.server import REJECTED_KEPT, TeachingServer
from tests.test_human import FakeClock, Ticker, _next_frame, _websocket_session, start_stepping


def _get(server: TeachingServer, path: str, headers: dict[str, str] | None = None) -> http.client.HTTPResponse:
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    connection.request("GET", path, headers=headers or {})
    response = connection.getresponse()
    response.body = response.read()  # type: ignore[attr-defined]
    connection.close()
    return response


@pytest.fixture
def running():
    """A server on loopback with a stepping Ticker behind it."""
    source = FeedbackSource(steps_per_second=30)
    server = TeachingServer(source, token="s3cret", task="Ticker: press good when the number goes up.", max_pages=2)
    server.start()
    env = HumanTeacher(Ticker(), source)
    worker, stop = start_stepping(env, source)
    yield server, source, env
    stop.set()
    source.close()
    worker.join(timeout=5)
    server.stop()


def test_page_needs_the_token_sets_it_as_a_strict_cookie_and_forbids_framing(running):
    server, _, _ = running
    own = {"Host": f"127.0.0.1:{server.port}"}
    base = server.base
    assert base.startswith("/s/") and len(base) == 19 and server.url.endswith(f"{base}/?token=s3cret")
    for path, headers in ((f"{base}/", own), (f"{base}/?token=wrong", own), (f"{base}/?token=s3cr%C3%A9t", own),
                          (f"{base}/", {**own, "Cookie": f"{server.cookie}=wrong"}), ("/", own),
                          ("/?token=wrong", own)):  # fmt: skip
        refused = _get(server, path, headers)
        assert refused.status == 403 and b"token" in refused.body, (path, headers)
        assert refused.getheader("X-Frame-Options") == "DENY"
    # The address without the session's path, with the token: sent on to it (an address from before the path).
    sent_on = _get(server, "/?token=s3cret", own)
    assert sent_on.status == 303 and sent_on.getheader("Location") == f"{base}/?token=s3cret"
    page = _get(server, f"{base}/?token=s3cret", own)
    assert page.status == 200 and b"teach the robot" in page.body
    cookie = page.getheader("Set-Cookie")
    assert cookie.startswith(f"{server.cookie}=s3cret;") and "HttpOnly" in cookie and "SameSite=strict" in cookie
    assert f"Path={base}/" in cookie  # sent to this server's path only, not to every server on the machine
    assert page.getheader("X-Frame-Options") == "DENY"
    csp = page.getheader("Content-Security-Policy")
    assert "frame-ancestors 'none'" in csp and "script-src 'nonce-" in csp and "unsafe-inline" not in csp.split("style")[0]
    nonce = csp.split("'nonce-")[1].split("'")[0]
    assert f'<script nonce="{nonce}">'.encode() in page.body
    again = _get(server, f"{base}/", {**own, "Cookie": f"{server.cookie}=s3cret"})  # a reload: the cookie alone
    assert again.status == 200 and b"teach the robot" in again.body
    # DNS rebinding: another name for this address, with the right token, is still refused.
    rebound = _get(server, f"{base}/?token=s3cret", {"Host": f"evil.example:{server.port}"})
    assert rebound.status == 400 and rebound.getheader("X-Frame-Options") == "DENY"
    for icon in ("/favicon.svg", f"{base}/favicon.svg"):
        assert _get(server, icon, own).getheader("Content-Type").startswith("image/svg+xml")
    assert sum("page request" in why for why in server.rejected) == 6


def test_websocket_refuses_foreign_origin_foreign_host_no_token_and_wrong_token(running):
    from websockets.exceptions import InvalidStatus

    server, source, _ = running
    url = f"http://127.0.0.1:{server.port}{server.base}/"
    own_origin = f"http://127.0.0.1:{server.port}"
    refusals = [
        ({"token": "s3cret", "origin": "http://evil.example"}, 403),  # another web page in the same browser
        ({"token": "s3cret", "origin": f"http://127.0.0.1:{server.port + 1}"}, 403),  # same site, other port
        ({"token": "s3cret", "origin": "null"}, 403),  # a sandboxed frame or a file
        ({"token": "wrong", "origin": own_origin}, 403),
        ({"token": "s3cr\u00e9t", "origin": own_origin}, 403),  # not ASCII: refused, not an exception
        ({"token": "", "origin": own_origin}, 403),
        ({"token": "s3cret", "additional_headers": {"Host": f"evil.example:{server.port}"}}, 400),
    ]
    for kwargs, status in refusals:
        token = kwargs.pop("token")
        with pytest.raises(InvalidStatus) as refused:
            _websocket_session(url, token or "-", **kwargs).close()
        assert refused.value.response.status_code == status, (token, kwargs)
    assert sum("foreign Origin" in why for why in server.rejected) == 3
    assert sum("no or wrong token" in why for why in server.rejected) == 3
    presses_before = len(source.take_log())
    # The page's own origin with the cookie (what the browser sends) is accepted; so is a script with the token.
    with _websocket_session(url, "-", origin=own_origin, additional_headers={"Cookie": f"{server.cookie}=s3cret"}) as ws:
        controls = json.loads(ws.recv(timeout=5))
        assert controls["type"] == "controls" and controls["task"].startswith("Ticker")
        assert _next_frame(ws)["type"] == "frame"
    with _websocket_session(url, "s3cret") as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "controls"
    assert presses_before == 0 and source.held == 0


def test_limits_pages_message_size_and_press_queue(running):
    from websockets.exceptions import ConnectionClosed

    server, source, _ = running
    url = server.url
    with _websocket_session(url) as first, _websocket_session(url) as second:
        with _websocket_session(url) as third:  # max_pages=2: told so, then closed
            messages = [json.loads(third.recv(timeout=5)) for _ in range(1)]
            assert messages[0]["type"] == "error" and "2 pages are open" in messages[0]["message"] and messages[0]["fatal"]
            with pytest.raises(ConnectionClosed):
                third.recv(timeout=5)
        first.send(json.dumps({"type": "feedback", "value": 1, "pad": "x" * 5000}))  # over 4 KiB: the connection ends
        with pytest.raises(ConnectionClosed) as closed:
            while True:
                first.recv(timeout=5)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009
        assert second.recv(timeout=5)  # the other page goes on
    source.pause()  # no steps take the presses: the queue fills up
    time.sleep(0.3)  # (once the step under way has taken what it found)
    accepted = 0
    for _ in range(source.max_pending + 10):
        accepted += server.handle('{"type": "feedback", "value": 1}', "flood") is None
    assert accepted == source.max_pending and "waiting for the robot" in server.rejected[-1]
    source.resume()


def test_handler_never_raises_and_the_rejection_log_is_bounded():
    source = FeedbackSource()
    server = TeachingServer(source, max_message_bytes=200_000)
    for text, why in [
        ("[" * 100_000 + "]" * 100_000, "not JSON"),  # nesting deeper than the parser's recursion
        ('{"type": "feedback", "value": ' + "9" * 5000 + "}", "not JSON"),  # beyond Python's digit limit
        ('{"type": "pace", "steps_per_second": NaN}', "not JSON"),
        ('{"type": "pace", "steps_per_second": 1e999}', "steps_per_second"),
        ('{"type": "shown", "seq": ' + "[" * 50 + "]" * 50 + "}", "seq"),
        ('{"type": ' + '"x' * 1000 + '"}', "not JSON"),
        ('{"type": {"nested": [1, 2, 3]}}', "unknown type"),
        ('{"type": "feedback", "value": true}', "feedback value"),
        ('{"type": "hold", "hold": "everything"}', "hold must be one of"),
        ("\ud800", "not JSON"),
        ("x" * 200_001, "at most 200000"),
    ]:
        reply = server.handle(text, "test")
        assert reply is not None and reply["type"] == "error" and why in reply["message"], (text[:60], reply)
        assert len(reply["message"]) < 400
    assert source.take_presses() == []
    for _ in range(REJECTED_KEPT + 50):
        server.handle("garbage", "flood")
    assert len(server.rejected) == REJECTED_KEPT and server.rejected_count == 11 + REJECTED_KEPT + 50


def test_bad_server_settings_are_refused():
    bad = [({"token": "é"}, "ASCII"), ({"token": " "}, "non-empty"), ({"max_pages": 0}, "max_pages"),
           ({"max_message_bytes": 1.5}, "max_message_bytes"), ({"host": "0.0.0.0"}, "allow_remote")]  # fmt: skip
    for kwargs, match in bad:
        with pytest.raises(ValueError, match=match):
            TeachingServer(FeedbackSource(), **kwargs)
    with pytest.raises(ValueError, match="max_pending"):
        FeedbackSource(max_pending=0)


def test_pages_hear_the_controls_on_connect_and_on_every_change_and_the_end(running):
    server, source, _ = running
    source.set_mode("toggle")
    source.toggle(1, "test")
    source.set_pace(17)
    with _websocket_session(server.url) as ws:
        controls = json.loads(ws.recv(timeout=5))  # a page opened (or reloaded) now learns the server's state
        assert controls["type"] == "controls" and controls["mode"] == "toggle" and controls["held"] == 1
        assert controls["steps_per_second"] == 17 and controls["paused"] is False and controls["teaching"] is True

        def next_controls() -> dict:
            while True:
                received = ws.recv(timeout=5)
                if isinstance(received, str) and json.loads(received)["type"] == "controls":
                    return json.loads(received)

        source.pause()
        assert next_controls()["paused"] is True
        source.resume()
        assert next_controls()["paused"] is False
        assert controls["hold"] == "pace" and server.handle('{"type": "hold", "hold": "updates"}', "page") is None
        assert next_controls()["hold"] == "updates" and source.hold == "updates"
        source.stop_teaching()
        changed = next_controls()
        assert changed["teaching"] is False and changed["held"] == 0
        source.close()
        messages = []
        with pytest.raises(Exception):  # noqa: B017  (the server closes the connection after "ended")
            while True:
                messages.append(ws.recv(timeout=5))
        assert json.loads([m for m in messages if isinstance(m, str)][-1]) == {"type": "ended"}


def test_the_session_file_records_pause_resume_pace_mode_and_stop(tmp_path):
    clock = FakeClock()
    source = FeedbackSource(steps_per_second=10, clock=clock)
    recorder = SessionRecorder(tmp_path / "session.jsonl", clock_start=clock(), env_id="Ticker")
    env = HumanTeacher(Ticker(), source, recorder=recorder, sleep=clock.sleep)
    env.reset(seed=0)
    actions = {3: lambda: source.set_pace(20, "page"), 5: lambda: source.set_mode("toggle", "page"),
               7: lambda: source.set_mode("press", "page"), 9: lambda: source.stop_teaching("page")}  # fmt: skip
    for step in range(1, 12):
        if step in actions:
            actions[step]()
        env.step(np.zeros(1, np.float32))
    source.pause("page")  # after the last step: kept by close()
    source.resume("page")
    env.close()
    recorder.close()
    session = load_session(tmp_path / "session.jsonl")
    assert session.header["format"] == 2
    got = [(c["control"], c["value"], c["step"], c["client"]) for c in session.controls]
    assert got == [("pace", 20.0, 3, "page"), ("mode", "toggle", 5, "page"), ("mode", "press", 7, "page"),
                   ("stop_teaching", None, 9, "page"), ("pause", None, 11, "page"), ("resume", None, 11, "page")]  # fmt: skip
    assert all(c["time"] >= 0 for c in session.controls)
    # A format-1 file (before control records) still reads.
    old = tmp_path / "old.jsonl"
    old.write_text('{"type": "session", "format": 1}\n')
    assert load_session(old).controls == []


def test_the_pace_the_person_saw_leaves_pauses_out():
    clock = FakeClock()
    source = FeedbackSource(steps_per_second=10, clock=clock)
    slept = []

    def sleep(seconds: float) -> None:
        slept.append(seconds)
        clock.sleep(seconds)

    env = HumanTeacher(Ticker(), source, sleep=sleep)
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(1, np.float32))
    original_wait = source.wait_while_paused
    source.wait_while_paused = lambda: (clock.sleep(30.0), True)[1]  # type: ignore[method-assign]  (a 30 s pause)
    env.step(np.zeros(1, np.float32))
    source.wait_while_paused = original_wait  # type: ignore[method-assign]
    for _ in range(19):
        env.step(np.zeros(1, np.float32))
        clock.t += 0.3 if _ == 10 else 0.0  # one slow step: a visible freeze
    assert env.paced_steps == 38  # the step after the pause starts a new interval
    assert env.session_pace == pytest.approx(38 / (37 * 0.1 + 0.3), rel=1e-6)  # not 39 steps over 34 s
    assert len(env.frame_gaps) == 1 and env.frame_gaps[0] == pytest.approx(0.3)


def test_wait_for_update_wakes_on_a_frame_or_a_control_change():
    source = FeedbackSource()
    started = time.monotonic()
    assert source.wait_for_update(-1, source.controls_version, timeout=0.2) is False
    assert time.monotonic() - started >= 0.19
    threading.Timer(0.05, lambda: source.publish(b"x", {})).start()
    assert source.wait_for_update(-1, source.controls_version, timeout=5) is True
    version = source.controls_version
    threading.Timer(0.05, source.pause).start()
    assert source.wait_for_update(0, version, timeout=5) is True and source.paused


def test_with_a_single_teacher_the_other_pages_only_watch():
    source = FeedbackSource(steps_per_second=10)
    server = TeachingServer(source, single_teacher=True)
    server.clients |= {"a", "b"}
    server.teacher = "a"
    assert server.role("a") == "teach" and server.role("b") == "watch"
    for message in ('{"type": "feedback", "value": 1}', '{"type": "pause"}', '{"type": "stop_teaching"}',
                    '{"type": "pace", "steps_per_second": 5}'):  # fmt: skip
        reply = server.handle(message, "b")
        assert reply is not None and "this page watches" in reply["message"]
    assert source.teaching and not source.paused and source.pace == 10
    assert server.handle('{"type": "shown", "seq": 0}', "b") is None  # watching is not refused
    assert server.handle('{"type": "feedback", "value": 1}', "a") is None
    everyone = TeachingServer(FeedbackSource(steps_per_second=10))
    assert everyone.role("anyone") == "teach" and everyone.handle('{"type": "pause"}', "b") is None


def test_a_session_that_waits_for_its_start_shows_its_first_frame_and_steps_only_once_started():
    source = FeedbackSource(steps_per_second=50, wait_for_start=True)
    env = HumanTeacher(Ticker(), source)
    assert not source.started and source.paused and source.controls()["started"] is False
    env.reset(seed=0)  # does not wait: the page gets the first frame
    assert source.latest() is not None and source.latest().status["step"] == 0
    source.pause()
    source.resume()  # neither starts it
    assert not source.started and source.paused
    stepped = threading.Event()
    threading.Thread(target=lambda: (env.step(np.zeros(1, np.float32)), stepped.set()), daemon=True).start()
    assert not stepped.wait(0.6)  # the first step waits
    source.start("page")
    assert stepped.wait(5) and source.started and not source.paused
    assert FeedbackSource().started  # without wait_for_start it runs from the start
