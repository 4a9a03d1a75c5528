"""
Property-based tests (hypothesis) of the feedback contract: whatever a teacher writes into ``info``, CAIR either
stores exactly what the contract says or raises ``ValueError`` before anything of that step is stored, and the
Teach buffer never holds a transition with a wrong feedback.
"""

from __future__ import annotations

import math
from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cair import CAIR
from sb3_cair.common.feedback import validate_feedback, validate_steps_ago
from sb3_cair.teachers import DelayedFeedback, ToggleFeedback
from tests.conftest import SMALL, taught_pendulum

HORIZON = 5
ABSENT = object()  # the info has no feedback_steps_ago key

# Anything a buggy teacher might write: numbers of every kind, strings, containers, arrays, None.
NUMBERS = st.one_of(
    st.integers(-3, 3),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([-1.0, 0.0, 1.0, 0.5, np.float32(1), np.int64(-1), np.int8(0), np.float64("nan")]),
)
ANY_VALUE = st.one_of(
    NUMBERS,
    st.booleans(),
    st.none(),
    st.text(max_size=3),
    st.lists(st.integers(-2, 7), max_size=4),
    st.tuples(st.integers(-1, 6)),
    NUMBERS.map(np.array),  # 0-d arrays
    st.lists(st.integers(-1, 6), max_size=3).map(np.array),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
)


def _expected_feedback(value):
    """The contract, written independently of the code: a real number equal to -1, 0 or 1 (not a bool)."""
    if isinstance(value, np.ndarray):
        if value.shape != ():
            return None
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    return int(value) if not math.isnan(value) and value in (-1, 0, 1) else None


def _expected_offsets(value):
    if value is None:
        return (0,)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not items:
        return None
    ok = all(isinstance(i, (int, np.integer)) and not isinstance(i, (bool, np.bool_)) and 0 <= i <= HORIZON for i in items)
    return tuple(int(i) for i in items) if ok else None


@given(ANY_VALUE)
def test_validate_feedback_accepts_exactly_the_contract(value):
    expected = _expected_feedback(value)
    if expected is None:
        with pytest.raises(ValueError, match="feedback"):
            validate_feedback(value)
    else:
        assert validate_feedback(value) == expected


@given(ANY_VALUE)
def test_validate_steps_ago_accepts_exactly_the_contract(value):
    expected = _expected_offsets(value)
    if expected is None:
        with pytest.raises(ValueError, match="feedback_steps_ago"):
            validate_steps_ago(value, "feedback_steps_ago", HORIZON)
    else:
        assert validate_steps_ago(value, "feedback_steps_ago", HORIZON) == expected


@pytest.fixture(scope="module")
def storing_model():
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=10_000, feedback_horizon=HORIZON, policy_kwargs=SMALL)
    model._setup_learn(1_000)
    return model


def _step_infos(model, feedback_info):
    """One step's arguments for _store_transition, with the given info."""
    obs = model.observation_space.sample()[None]
    action = model.action_space.sample()[None]
    return action, obs, np.zeros(1, dtype=np.float32), np.zeros(1, dtype=bool), [feedback_info]


@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    feedback=ANY_VALUE,
    steps_ago=st.one_of(st.just(ABSENT), ANY_VALUE),
    key_present=st.booleans(),
)
def test_whatever_the_info_holds_nothing_wrong_is_stored(storing_model, feedback, steps_ago, key_present):
    model = storing_model
    info = {}
    if key_present:
        info["feedback"] = feedback
    if steps_ago is not ABSENT:
        info["feedback_steps_ago"] = steps_ago
    env_before, teach_before = model.replay_buffer.pos, model.teach_buffer.size()
    recent_before = len(model._recent[0])
    value = _expected_feedback(feedback) if key_present else None
    offsets = _expected_offsets(None if steps_ago is ABSENT else steps_ago)
    known = recent_before + 1  # the transition being stored is offset 0
    valid = value is not None and offsets is not None and (value == 0 or max(offsets) < known)
    action, obs, reward, done, infos = _step_infos(model, info)
    model._last_original_obs = model._last_obs = model.observation_space.sample()[None]
    if not valid:
        with pytest.raises(ValueError):
            model._store_transition(model.replay_buffer, action, obs, reward, done, infos)
        assert (model.replay_buffer.pos, model.teach_buffer.size(), len(model._recent[0])) == (
            env_before, teach_before, recent_before,
        )  # fmt: skip
        return
    model._store_transition(model.replay_buffer, action, obs, reward, done, infos)
    assert model.replay_buffer.pos == env_before + 1
    added = 0 if value == 0 else len(offsets)
    assert model.teach_buffer.size() == min(teach_before + added, model.teach_buffer.buffer_size)
    if added:
        stored = model.teach_buffer.rewards[teach_before : teach_before + added, 0]
        assert np.all(stored == value)
    assert set(np.unique(model.teach_buffer.rewards[: model.teach_buffer.size()])) <= {-1.0, 1.0}


class _Bookkeeping(gym.Wrapper):
    """Innermost: numbers the transitions of its env (across resets) and remembers the observation each started from."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.t, self.last_obs, self.obs_of = 0, None, {}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.last_obs = obs
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        self.obs_of[self.t] = np.asarray(self.last_obs, dtype=np.float32).tobytes()
        self.last_obs = obs
        info["transition_t"] = self.t
        return obs, reward, terminated, truncated, info


class _Heard(gym.Wrapper):
    """Outermost: records what the learner is told on each step (value, offsets), independently of CAIR."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.heard = []

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.heard.append((info["transition_t"], info["feedback"], info.get("feedback_steps_ago", 0)))
        return obs, reward, terminated, truncated, info


@settings(max_examples=8, deadline=None)
@given(
    lengths=st.lists(st.integers(3, 12), min_size=2, max_size=3),
    delay=st.integers(0, 4),
    toggle=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_several_envs_ending_at_different_steps_store_what_was_said(lengths, delay, toggle, seed):
    """Episodes of different lengths per env, resets in the middle of a delay or a toggle: the Teach buffer holds
    exactly the (transition, feedback) pairs the learner was told about, each credited to the right transition."""
    from sb3_cair.teachers import CallableTeacher

    rng = np.random.default_rng(seed)
    books, ears = [], []

    def make(n):
        def thunk():
            book = _Bookkeeping(gym.wrappers.TimeLimit(gym.make("Pendulum-v1").unwrapped, max_episode_steps=n))
            env = CallableTeacher(book, lambda *_: int(rng.choice([-1, 0, 1])))
            env = ToggleFeedback(env, reaction_steps=1) if toggle else env
            env = DelayedFeedback(env, steps=delay) if delay else env
            ear = _Heard(env)
            books.append(book)
            ears.append(ear)
            return ear

        return thunk

    venv = DummyVecEnv([make(n) for n in lengths])
    model = CAIR("MlpPolicy", venv, learning_starts=10_000, feedback_horizon=10, policy_kwargs=SMALL, seed=seed)
    model.learn(45)
    expected = Counter()
    for book, ear in zip(books, ears, strict=True):
        for t, value, offsets in ear.heard:
            if value != 0:
                for d in np.atleast_1d(offsets):
                    expected[(book.obs_of[t - int(d)], float(value))] += 1
    n = model.teach_buffer.size()
    stored = Counter(
        (model.teach_buffer.observations[i, 0].astype(np.float32).tobytes(), float(model.teach_buffer.rewards[i, 0]))
        for i in range(n)
    )
    assert stored == expected
    assert set(np.unique(model.teach_buffer.rewards[:n, 0])) <= {-1.0, 1.0}


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    bad=st.sampled_from([np.nan, np.inf, -np.inf]),
    where=st.sampled_from(["observation", "reward", "terminal observation"]),
    index=st.integers(0, 2),
)
def test_nan_or_inf_in_a_step_is_refused_before_storing(storing_model, bad, where, index):
    model = storing_model
    action, obs, reward, done, _ = _step_infos(model, {})
    info = {"feedback": 1}
    if where == "observation":
        obs[0, index] = bad
    elif where == "reward":
        reward[0] = bad
    else:
        done[0] = True
        terminal = model.observation_space.sample()
        terminal[index] = bad
        info["terminal_observation"] = terminal
    model._last_original_obs = model._last_obs = model.observation_space.sample()[None]
    before = (model.replay_buffer.pos, model.teach_buffer.size(), len(model._recent[0]))
    with pytest.raises(ValueError, match=r"NaN or inf.*VecCheckNan"):
        model._store_transition(model.replay_buffer, action, obs, reward, done, [info])
    assert (model.replay_buffer.pos, model.teach_buffer.size(), len(model._recent[0])) == before


def _teacher_stacks():
    from sb3_cair.teachers import NoisyFeedback, OracleTeacher, PendulumTeacher, PushTeacher, SeeableTeacher

    return {
        "pendulum": lambda: ToggleFeedback(PendulumTeacher(gym.make("Pendulum-v1")), reaction_steps=1),
        "walker": lambda: DelayedFeedback(NoisyFeedback(SeeableTeacher(gym.make("BipedalWalker-v3")), flip_prob=0.2), steps=2),
        "push": lambda: PushTeacher(gym.make("RobotPushMulti-v0")),
        "oracle": lambda: OracleTeacher(gym.make("RobotPushMulti-v0")),
    }


@pytest.fixture(scope="module")
def teacher_envs():
    envs = {name: make() for name, make in _teacher_stacks().items()}
    for i, env in enumerate(envs.values()):
        env.reset(seed=i)
    return envs


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(sorted(_teacher_stacks())),
    actions=st.lists(st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False), min_size=1, max_size=8),
)
def test_teachers_give_valid_feedback_for_out_of_bounds_actions(teacher_envs, name, actions):
    """Actions outside the bounds (a user's own loop, a bug upstream) still get feedback in {-1, 0, +1}."""
    env = teacher_envs[name]
    for value in actions:
        action = np.full(env.action_space.shape, value, dtype=np.float32)
        _, _, terminated, truncated, info = env.step(action)
        assert info["feedback"] in (-1, 0, 1)
        offsets = info.get("feedback_steps_ago", 0)
        assert all(0 <= int(o) <= 10 for o in np.atleast_1d(offsets))
        if terminated or truncated:
            env.reset()


def test_a_non_finite_action_on_robot_push_multi_says_so(teacher_envs):
    with pytest.raises(ValueError, match="non-finite action"):
        teacher_envs["push"].step(np.array([np.nan, 0.0], dtype=np.float32))
