"""Teachers and imperfect-teacher modifiers: rules on hand-made states, statistics, composition, rebuilding."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import SAC
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env

import sb3_cair  # noqa: F401
from sb3_cair import CAIR
from sb3_cair.teachers import (
    CallableTeacher,
    DelayedFeedback,
    FeedbackBudget,
    GoalPushTeacher,
    NoisyFeedback,
    OracleTeacher,
    PendulumTeacher,
    PushGoalTeacher,
    PushTeacher,
    SeeableTeacher,
    SparseFeedback,
    ToggleFeedback,
)
from tests.conftest import SMALL


def always(value):
    return lambda obs, action, reward, next_obs, terminated, info: value


def feedback_stream(env, n, seed=0, actions=None):
    env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for t in range(n):
        action = env.action_space.sample() if actions is None else actions[t]
        _, _, terminated, truncated, info = env.step(action)
        out.append((info["feedback"], info.get("feedback_steps_ago")))
        if terminated or truncated:
            env.reset()
    return out


def binomial_bound(n, p, sigmas=4.0):
    return sigmas * np.sqrt(n * p * (1 - p))


# ------------------------------------------------------------------ SeeableTeacher


def _walker_obs(speed=0.2, vertical=0.0, contact_a=0.0, contact_b=1.0):
    obs = np.zeros(24, dtype=np.float32)
    obs[2], obs[3], obs[8], obs[13] = speed, vertical, contact_a, contact_b
    return obs


@pytest.mark.parametrize(
    "obs_kwargs, reward, expected",
    [
        ({}, 0.1, 1),
        (dict(speed=0.11), 0.1, 1),
        (dict(speed=0.09), 0.1, -1),  # too slow to see
        (dict(vertical=-0.09), 0.1, 1),
        (dict(vertical=-0.11), 0.1, -1),  # dropping
        (dict(contact_a=1.0, contact_b=1.0), 0.1, -1),  # both legs on the ground
        (dict(contact_a=1.0, contact_b=0.0), 0.1, 1),
        ({}, -89.0, 1),
        ({}, -100.0, -1),  # fell
    ],
)
def test_seeable_rule(obs_kwargs, reward, expected):
    teacher = SeeableTeacher(gym.make("BipedalWalker-v3"))
    assert teacher.feedback(None, None, reward, _walker_obs(**obs_kwargs), False, {}) == expected


def test_seeable_thresholds_are_parameters():
    teacher = SeeableTeacher(gym.make("BipedalWalker-v3"), min_speed=0.3, require_leg_off_ground=False)
    assert teacher.feedback(None, None, 0.0, _walker_obs(speed=0.2), False, {}) == -1
    assert teacher.feedback(None, None, 0.0, _walker_obs(speed=0.4, contact_a=1.0), False, {}) == 1


def test_task_specific_teachers_refuse_other_tasks():
    with pytest.raises(ValueError, match="BipedalWalker"):
        SeeableTeacher(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="BipedalWalker"):
        SeeableTeacher(gym.make("LunarLander-v3", continuous=True))
    with pytest.raises(ValueError, match="not InfoEnv24"):  # the right shape, but another task
        gym.register(
            "InfoEnv24-v0",
            entry_point=lambda: gym.wrappers.TransformObservation(
                gym.make("BipedalWalker-v3"), lambda o: o, gym.make("BipedalWalker-v3").observation_space
            ),
        )
        SeeableTeacher(gym.make("InfoEnv24-v0"))
    with pytest.raises(ValueError, match="Robot Push Multi"):
        PushTeacher(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="Pendulum"):
        PendulumTeacher(gym.make("BipedalWalker-v3"))


# ------------------------------------------------------------------ Push teachers


def _rpm(teacher_class, **kwargs):
    env = teacher_class(gym.make("RobotPushMulti-v0"), **kwargs)
    env.reset(seed=0)
    return env, env.unwrapped


def test_push_teacher_on_placed_states():
    env, task = _rpm(PushTeacher)
    centre = task.initial_gripper_xpos[:2]
    # ball far from the gripper, at rest: not pushing
    task.set_ball_position(centre + np.array([0.09, 0.05]))
    assert env.step(np.zeros(2, dtype=np.float32))[4]["feedback"] == -1
    # ball right in front of the gripper, gripper moving into it: contact, pushing
    task.set_ball_position(centre + np.array([0.05, 0.0]))
    said = [env.step(np.array([0.6, 0.0], dtype=np.float32))[4]["feedback"] for _ in range(4)]
    assert said[-1] == 1 and task.push_state().ball_vel[0] > 0
    # the gripper backs off and the ball is left alone: not pushing once it is away
    for _ in range(6):
        info = env.step(np.array([-1.0, 0.0], dtype=np.float32))[4]
    assert info["feedback"] == -1


def test_pushing_rule_without_contact():
    env, task = _rpm(PushTeacher)
    grip = task.push_state().gripper_pos[:2]
    task.set_ball_position(grip + np.array([0.055, 0.0]))  # next to the gripper, not touching
    assert not task.push_state().contact and not env.is_pushing()  # at rest
    task.set_ball_position(grip + np.array([0.055, 0.0]), velocity=np.array([0.1, 0.0]))
    assert not task.push_state().contact and env.is_pushing()  # rolling away from the gripper's push
    task.set_ball_position(grip + np.array([0.055, 0.0]), velocity=np.array([0.015, 0.0]))
    assert not env.is_pushing()  # below min_ball_speed
    task.set_ball_position(grip + np.array([0.12, 0.0]), velocity=np.array([0.1, 0.0]))
    assert not env.is_pushing()  # rolling, but far from the gripper


def test_push_goal_teacher_rewards_ball_at_goal():
    push, push_task = _rpm(PushTeacher)
    pg, pg_task = _rpm(PushGoalTeacher)
    for task in (push_task, pg_task):
        task.set_ball_position(task.goal_positions[1, :2])
    assert pg.step(np.zeros(2, dtype=np.float32))[4]["feedback"] == 1
    assert push.step(np.zeros(2, dtype=np.float32))[4]["feedback"] == -1


def test_goal_push_teacher_on_placed_states():
    env, task = _rpm(GoalPushTeacher)
    grip = task.push_state().gripper_pos[:2]
    towards = (task.goal_positions[3, :2] - (grip + 0.04)) / np.linalg.norm(task.goal_positions[3, :2] - (grip + 0.04))

    def said(offset, velocity):
        task.set_ball_position(grip + offset, velocity=velocity)
        return env.feedback(None, None, -1.0, None, False, {})

    beside = np.array([0.04, 0.04])  # next to the gripper (0.057 m), nearest goal: index 3
    assert not task.push_state().contact
    assert said(beside, 0.1 * towards) == 1  # the ball moves towards its nearest goal, the gripper at it
    assert env.speed_towards_goal() == pytest.approx(0.1, abs=1e-3)
    assert said(beside, -0.1 * towards) == -1  # away from it
    assert said(beside, 0.03 * towards) == -1  # towards it, below min_goal_speed
    assert said(beside, 0.1 * np.array([-towards[1], towards[0]])) == -1  # across
    assert said(beside + 0.03, 0.1 * towards) == -1  # towards it, but the gripper is not at the ball
    assert said(task.goal_positions[3, :2] - grip, None) == 1  # at a goal, left alone
    assert said(np.array([0.09, 0.05]), None) == -1  # at rest away from the goals
    # its settings are recorded: the spec rebuilds it
    custom = GoalPushTeacher(gym.make("RobotPushMulti-v0"), min_goal_speed=0.2)
    assert gym.make(custom.spec).min_goal_speed == 0.2


def test_goal_push_teacher_is_fooled_by_neither_pushing_elsewhere_nor_standing_still():
    # Along the scripted policies of benchmarks/scripted_policies.py: it approves most of the expert's steps and few
    # of a pusher's that sends the ball in a random direction, where the push teacher approves both alike.
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from scripted_policies import run

    expert, _ = run("RobotPushMulti-v0", "expert", episodes=3, first_seed=1000)
    elsewhere, _ = run("RobotPushMulti-v0", "push in a random direction per episode", episodes=3, first_seed=1000)
    assert expert["approved"]["goalpush"] > 0.8 > 0.2 > elsewhere["approved"]["goalpush"]
    assert elsewhere["approved"]["push"] > elsewhere["approved"]["goalpush"]


@pytest.mark.parametrize("kwargs", [dict(min_goal_speed=-0.1), dict(min_goal_speed=float("nan")), dict(near_distance=0)])
def test_goal_push_teacher_bad_thresholds(kwargs):
    with pytest.raises(ValueError, match="must be a"):
        GoalPushTeacher(gym.make("RobotPushMulti-v0"), **kwargs)


# ------------------------------------------------------------------ OracleTeacher


def test_oracle_compares_in_normalized_units():
    oracle = lambda obs: np.array([1.0], dtype=np.float32)  # noqa: E731  (Pendulum's bounds are [-2, 2])
    env = OracleTeacher(gym.make("Pendulum-v1"), oracle, tolerance=0.2)
    assert env.feedback(None, np.array([1.35]), 0, None, False, {}) == 1  # 0.35 / 2 = 0.175 normalized
    assert env.feedback(None, np.array([1.45]), 0, None, False, {}) == -1  # 0.225
    assert env.feedback(None, np.array([5.0]), 0, None, False, {}) == -1  # clipped to 2: 0.5


def test_oracle_from_model_and_path(tmp_path):
    model = SAC("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs=SMALL, seed=0)
    model.save(tmp_path / "oracle")
    obs = np.array([1.0, 0.0, 0.0], dtype=np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    paths = [(str(tmp_path / "oracle.zip"), "sac"), (str(tmp_path / "oracle"), None), (str(tmp_path / "oracle"), SAC)]
    for policy, algo in [(model, None), *paths]:
        env = OracleTeacher(gym.make("Pendulum-v1"), policy, algo=algo)
        np.testing.assert_allclose(env.oracle_action(obs), expected, rtol=1e-6)
        assert env.feedback(obs, expected, 0, None, False, {}) == 1
    with pytest.raises(ValueError, match="no saved model"):
        OracleTeacher(gym.make("Pendulum-v1"), str(tmp_path / "missing.zip"))
    with pytest.raises(ValueError, match=r"unknown algo 'ppo'.*or the algorithm's class"):
        OracleTeacher(gym.make("Pendulum-v1"), str(tmp_path / "oracle.zip"), algo="ppo")


def test_oracle_action_space_must_match():
    walker_model = SAC("MlpPolicy", gym.make("BipedalWalker-v3"), policy_kwargs=SMALL)
    with pytest.raises(ValueError, match="action space"):
        OracleTeacher(gym.make("Pendulum-v1"), walker_model)
    with pytest.raises(ValueError, match="needs a policy"):
        OracleTeacher(gym.make("Pendulum-v1"))


def test_oracle_default_on_rpm_is_the_expert():
    env = OracleTeacher(gym.make("RobotPushMulti-v0"))
    obs, _ = env.reset(seed=0)
    said = []
    for _ in range(30):
        obs, _, _, _, info = env.step(env.oracle_action(obs))
        said.append(info["feedback"])
    assert said == [1] * 30


# ------------------------------------------------------------------ modifiers


def test_noisy_flip_rate_within_binomial_bound():
    n, p = 4000, 0.2
    env = NoisyFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(1)), flip_prob=p)
    values = np.array([f for f, _ in feedback_stream(env, n, seed=3)])
    flips = int((values == -1).sum())
    assert abs(flips - n * p) < binomial_bound(n, p) and set(values) == {-1, 1}
    silent = NoisyFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(0)), flip_prob=1.0)
    assert {f for f, _ in feedback_stream(silent, 50)} == {0}


def test_sparse_rate_and_every():
    n, p = 4000, 0.3
    env = SparseFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(-1)), prob=p)
    values = np.array([f for f, _ in feedback_stream(env, n, seed=1)])
    assert abs((values != 0).sum() - n * p) < binomial_bound(n, p) and set(values) == {-1, 0}
    every = SparseFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(1)), every=4)
    values = [f for f, _ in feedback_stream(every, 400)]  # Pendulum episodes are 200 steps: 200 % 4 == 0
    assert values == ([0, 0, 0, 1] * 100)


def test_delay_alignment():
    inner = PendulumTeacher(gym.make("Pendulum-v1"))
    delayed = DelayedFeedback(PendulumTeacher(gym.make("Pendulum-v1")), steps=3)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2, 2, size=(450, 1)).astype(np.float32)
    direct = feedback_stream(inner, 450, actions=actions)
    late = feedback_stream(delayed, 450, actions=actions)
    assert late[:3] == [(0, None)] * 3
    assert [f for f, _ in late[3:]] == [f for f, _ in direct[:-3]]  # across the reset at step 200 too
    assert {s for _, s in late[3:]} == {3}
    double = DelayedFeedback(DelayedFeedback(PendulumTeacher(gym.make("Pendulum-v1")), steps=2), steps=1)
    late2 = feedback_stream(double, 450, actions=actions)
    assert [f for f, _ in late2[3:]] == [f for f, _ in direct[:-3]] and {s for _, s in late2[3:]} == {3}


def test_toggle_holds_and_reacts_late():
    opinions = [0, 1, 1, -1, -1, -1, -1, 0, 0, 1, -1, -1, -1, -1]
    step = {"t": 0}

    def teacher(obs, action, reward, next_obs, terminated, info):
        value = opinions[step["t"]]
        step["t"] += 1
        return value

    env = ToggleFeedback(CallableTeacher(gym.make("Pendulum-v1"), teacher), reaction_steps=2)
    heard = [f for f, _ in feedback_stream(env, len(opinions))]
    # opinion +1 from step 1 -> pressed at step 3; -1 from step 3 -> pressed at step 5; silence holds -1;
    # +1 at step 9 then back to -1 at step 10 (before the press lands) -> no press, -1 holds.
    assert heard == [0, 0, 0, 1, 1, -1, -1, -1, -1, -1, -1, -1, -1, -1]
    instant = ToggleFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(1)), reaction_steps=0)
    assert [f for f, _ in feedback_stream(instant, 5)] == [1] * 5


def test_toggle_resets_with_the_episode():
    env = ToggleFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(1)), reaction_steps=1)
    heard = [f for f, _ in feedback_stream(env, 203)]
    assert heard[:3] == [0, 1, 1] and heard[200:] == [0, 1, 1]


def test_budget_exhaustion():
    env = FeedbackBudget(SparseFeedback(CallableTeacher(gym.make("Pendulum-v1"), always(1)), every=2), max_feedback=25)
    heard = [f for f, _ in feedback_stream(env, 300)]
    assert sum(heard) == 25 and heard[:50] == [0, 1] * 25 and set(heard[50:]) == {0} and env.remaining == 0


@pytest.mark.parametrize(
    "make",
    [
        lambda e: NoisyFeedback(e, flip_prob=1.5),
        lambda e: NoisyFeedback(e, flip_prob=-0.1),
        lambda e: SparseFeedback(e, prob=2),
        lambda e: SparseFeedback(e),
        lambda e: SparseFeedback(e, every=0),
        lambda e: DelayedFeedback(e, steps=-1),
        lambda e: ToggleFeedback(e, reaction_steps=-2),
        lambda e: FeedbackBudget(e, max_feedback=-5),
        lambda e: FeedbackBudget(e, max_feedback=2.5),
    ],
)
def test_modifier_bad_parameters(make):
    with pytest.raises(ValueError):
        make(CallableTeacher(gym.make("Pendulum-v1"), always(1)))


def test_modifier_needs_a_teacher_inside():
    with pytest.raises(ValueError, match="wrap a teacher first"):
        NoisyFeedback(gym.make("Pendulum-v1"), flip_prob=0.1)


def test_two_teachers_on_one_key_are_refused():
    env = PendulumTeacher(PendulumTeacher(gym.make("Pendulum-v1")))
    env.reset(seed=0)
    with pytest.raises(AssertionError, match="already has"):
        env.step(env.action_space.sample())


def test_callable_teacher_output_is_validated():
    env = CallableTeacher(gym.make("Pendulum-v1"), always(0.5))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="-1, 0 or"):
        env.step(env.action_space.sample())


# ------------------------------------------------------------------ composition, seeding, rebuilding


def _stack(base):
    return FeedbackBudget(
        ToggleFeedback(
            DelayedFeedback(SparseFeedback(NoisyFeedback(PendulumTeacher(base), flip_prob=0.2), prob=0.5), steps=2)
        ),
        max_feedback=300,
    )


def test_stack_leaves_the_env_untouched_and_is_seeded():
    plain = gym.make("Pendulum-v1")
    stacked = _stack(gym.make("Pendulum-v1"))
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2, 2, size=(300, 1)).astype(np.float32)
    for env in (plain, stacked):
        env.reset(seed=4)
    for a in actions:
        o1, r1, t1, tr1, _ = plain.step(a)
        o2, r2, t2, tr2, _ = stacked.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, tr1) == (r2, t2, tr2)
    first = feedback_stream(_stack(gym.make("Pendulum-v1")), 300, seed=7, actions=actions)
    again = feedback_stream(_stack(gym.make("Pendulum-v1")), 300, seed=7, actions=actions)
    other = feedback_stream(_stack(gym.make("Pendulum-v1")), 300, seed=8, actions=actions)
    assert first == again and first != other


def test_spec_rebuilds_wrapper_stacks():
    env = _stack(gym.make("Pendulum-v1"))
    rebuilt = gym.make(env.spec)
    names = []
    e = rebuilt
    while isinstance(e, gym.Wrapper):
        names.append(type(e).__name__)
        e = e.env
    assert names[:6] == [
        "FeedbackBudget",
        "ToggleFeedback",
        "DelayedFeedback",
        "SparseFeedback",
        "NoisyFeedback",
        "PendulumTeacher",
    ]
    assert rebuilt.max_feedback == 300 and rebuilt.env.env.steps == 2
    actions = np.random.default_rng(0).uniform(-2, 2, size=(100, 1)).astype(np.float32)
    assert feedback_stream(rebuilt, 100, seed=1, actions=actions) == feedback_stream(env, 100, seed=1, actions=actions)
    walker = gym.make(SparseFeedback(SeeableTeacher(gym.make("BipedalWalker-v3"), min_speed=0.2), every=2).spec)
    assert walker.env.min_speed == 0.2 and walker.every == 2


@pytest.mark.parametrize(
    "make",
    [
        lambda: SparseFeedback(NoisyFeedback(SeeableTeacher(gym.make("BipedalWalker-v3")), flip_prob=0.1), prob=0.3),
        lambda: ToggleFeedback(PushGoalTeacher(gym.make("RobotPushMulti-v0")), reaction_steps=2),
        lambda: DelayedFeedback(OracleTeacher(gym.make("RobotPushMulti-v0")), steps=2),
        lambda: FeedbackBudget(PendulumTeacher(gym.make("Pendulum-v1")), max_feedback=3),
    ],
)
def test_check_env_through_wrappers(make):
    env = make()
    gym_check_env(env, skip_render_check=True)
    if env.spec.id.startswith("BipedalWalker"):
        # BipedalWalker-v3 itself fails SB3's check (it returns a numpy float32 reward); the wrappers change nothing.
        with pytest.raises(AssertionError, match="reward"):
            sb3_check_env(gym.make("BipedalWalker-v3"), warn=True)
        with pytest.raises(AssertionError, match="reward"):
            sb3_check_env(make(), warn=True)
    else:
        sb3_check_env(make(), warn=True)


def test_teachers_in_a_vec_env():
    venv = make_vec_env(
        "Pendulum-v1", n_envs=2, seed=0, wrapper_class=lambda e: NoisyFeedback(PendulumTeacher(e), flip_prob=0.1)
    )
    venv.reset()
    for _ in range(5):
        *_, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        assert all(info["feedback"] in (-1, 1) for info in infos)


# ------------------------------------------------------------------ wiring: a short CAIR run with each teacher


@pytest.mark.parametrize(
    "make",
    [
        lambda: SeeableTeacher(gym.make("BipedalWalker-v3")),
        lambda: PushTeacher(gym.make("RobotPushMulti-v0")),
        lambda: PushGoalTeacher(gym.make("RobotPushMulti-v0")),
        lambda: SparseFeedback(OracleTeacher(gym.make("RobotPushMulti-v0")), prob=0.5),
        lambda: DelayedFeedback(ToggleFeedback(PendulumTeacher(gym.make("Pendulum-v1")), reaction_steps=1), steps=3),
    ],
)
def test_cair_runs_with_each_teacher(make):
    env = make()
    model = CAIR("MlpPolicy", env, learning_starts=100, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(250)
    assert model.teach_buffer.size() > 0 and model._teach_n_updates > 0


def test_delayed_feedback_reaches_the_transition_it_is_about():
    """End to end: with a 3-step delay, each Teach transition carries what the teacher said about it."""
    teacher = PendulumTeacher(gym.make("Pendulum-v1"))
    env = DelayedFeedback(teacher, steps=3)
    model = CAIR("MlpPolicy", env, learning_starts=10_000, policy_kwargs=SMALL, seed=0)
    model.learn(450)  # random actions, across two episode resets
    n = model.teach_buffer.size()
    assert n == 450 - 3
    obs = model.teach_buffer.observations[:n, 0]
    actions = model.policy.unscale_action(model.teach_buffer.actions[:n, 0])
    expected = [teacher.feedback(o, a, 0.0, None, False, {}) for o, a in zip(obs, actions, strict=True)]
    np.testing.assert_array_equal(model.teach_buffer.rewards[:n, 0], expected)


def test_teacher_without_a_rule_cannot_be_made():
    from sb3_cair.teachers import Teacher

    with pytest.raises(TypeError, match="abstract"):
        Teacher(gym.make("Pendulum-v1"))
