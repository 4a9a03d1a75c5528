"""A scripted person in simulated time (sb3_cair.human.simulated): reaction, errors, rate, toggle, and the session."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_cair.human import FeedbackSource, HumanTeacher
from sb3_cair.human.simulated import PersonClock, SimulatedPerson
from sb3_cair.teachers.base import CallableTeacher
from tests.test_human import Ticker


def session(rule, pace=10.0, **person_kwargs):
    clock = PersonClock(100.0)
    source = FeedbackSource(steps_per_second=pace, clock=clock)
    judged = CallableTeacher(Ticker(render_mode=None), rule, key="judgement")
    person = SimulatedPerson(judged, source, clock, seed=0, **person_kwargs)
    return clock, source, person, HumanTeacher(person, source, sleep=clock.sleep, encode=lambda frame: b"")


def run(env, steps):
    env.reset(seed=0)
    infos = []
    for _ in range(steps):
        *_, terminated, truncated, info = env.step(np.zeros(1, np.float32))
        infos.append(info)
        if terminated or truncated:
            env.reset()
    return infos


def test_the_clock_runs_what_falls_due_while_it_sleeps_each_at_its_time():
    clock, seen = PersonClock(0.0), []
    clock.at(0.25, lambda: seen.append(clock()))
    clock.at(0.05, lambda: seen.append(clock()))
    clock.at(3.0, lambda: seen.append(clock()))
    clock.sleep(1.0)
    assert seen == [0.05, 0.25] and clock() == 1.0


def test_presses_follow_the_frames_after_a_reaction_at_most_three_a_second_some_wrong():
    # Half the transitions good, half bad, in runs of 3 steps (0.3 s at 10 steps/s); a person who never holds.
    rule = lambda obs, action, reward, next_obs, terminated, info: 1 if (round(next_obs[0] * 1000) // 3) % 2 else -1  # noqa: E731
    _, source, person, env = session(rule, error_rate=0.1, hold_after=None)
    infos = run(env, 3000)  # 300 s
    stats = person.stats()
    assert 280 <= stats["decisions"] <= 3 * 300 and stats["presses"] <= stats["decisions"]
    assert 0.05 < stats["errors"] / stats["decisions"] < 0.15  # 10% wrong
    assert stats["good"] + stats["bad"] == stats["decisions"] and stats["good"] == stats["good_right"] + stats["good_wrong"]
    rule_good = stats["good_right"] + stats["errors"] - stats["good_wrong"]  # the rule's "good"s, some pressed "bad"
    assert 0.05 < stats["good_wrong"] / (stats["decisions"] - rule_good) < 0.15  # 10% of the rule's "bad"s flipped
    assert source.mode == "press"
    credited = [info for info in infos if info["feedback"] != 0]
    assert len(credited) >= 0.9 * stats["presses"]  # almost every press lands in the window of frames it is about
    # Credited to the frames of the window (0.1-0.8 s before the press, and the one on screen at its far end),
    # counted back from the transition the press reached: 2 to 10 steps at 10 steps/s.
    offsets = [o for info in credited for o in info["feedback_steps_ago"]]
    assert min(offsets) >= 2 and max(offsets) <= 10


def test_a_steady_judgement_is_held_in_toggle_mode_and_a_changed_one_switches_the_hold():
    state = {"good": True}
    rule = lambda obs, action, reward, next_obs, terminated, info: 1 if state["good"] else -1  # noqa: E731
    _, source, _, env = session(rule, error_rate=0.0)
    infos = run(env, 40)  # 4 s of good behaviour
    assert source.mode == "toggle" and source.held == 1
    assert all(info["feedback"] == 1 for info in infos[-15:])  # every step carries the held value
    state["good"] = False
    infos = run(env, 20)
    assert source.held == -1 and infos[-1]["feedback"] == -1  # switched after the person's reaction
    # Flipping twice within 2 s sends the person back to single presses.
    state["good"] = True
    run(env, 8)
    state["good"] = False
    run(env, 12)
    assert source.mode == "press"
    run(env, 30)  # steady again: held again
    assert source.mode == "toggle" and source.held == -1


def test_bad_person_settings_are_refused():
    rule = lambda *args: 1  # noqa: E731
    clock = PersonClock()
    judged = CallableTeacher(Ticker(render_mode=None), rule, key="judgement")
    with pytest.raises(ValueError, match="clock=clock"):
        SimulatedPerson(judged, FeedbackSource(), clock)
    source = FeedbackSource(clock=clock)
    for bad, match in ((dict(reaction=(0.8, 0.3)), "reaction"), (dict(error_rate=1.5), "error_rate"),
                       (dict(max_rate=0), "max_rate")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            SimulatedPerson(judged, source, clock, **bad)
    person = SimulatedPerson(CallableTeacher(Ticker(render_mode=None), rule), source, clock)  # writes "feedback"
    env = HumanTeacher(person, source, sleep=clock.sleep, encode=lambda frame: b"")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="key='judgement'"):
        env.step(np.zeros(1, np.float32))
