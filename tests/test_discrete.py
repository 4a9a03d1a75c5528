"""Robot Push Multi with discrete actions: the action table, the wrapper's errors, the restricted expert, the
discrete oracle, and teachers of the continuous action inside the wrapper."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

import sb3_cair  # noqa: F401  (registers the tasks)
from sb3_cair.envs import DiscreteDisplacements, DiscreteRobotPushMultiExpert, displacement_table
from sb3_cair.envs.robot_push_multi import RobotPushMultiEnv
from sb3_cair.teachers import DiscreteOracleTeacher, OracleTeacher, PushGoalTeacher, SparseFeedback


def test_default_table_is_stay_then_eight_directions_at_two_magnitudes():
    env = gym.make("RobotPushMultiDiscrete-v0")
    table = env.get_wrapper_attr("table")
    assert env.action_space == gym.spaces.Discrete(17) and table.shape == (17, 2)
    assert np.array_equal(table[0], [0, 0])
    norms = np.linalg.norm(table[1:], axis=1)
    np.testing.assert_allclose(norms, [0.5] * 8 + [1.0] * 8, atol=1e-6)
    angles = np.degrees(np.arctan2(table[1:9, 1], table[1:9, 0])) % 360
    np.testing.assert_allclose(angles, np.arange(0, 360, 45), atol=1e-4)
    assert np.all(np.abs(table) <= 1.0)
    assert env.observation_space == gym.make("RobotPushMulti-v0").observation_space
    check_env(env, warn=False)


def test_each_action_moves_the_gripper_its_way():
    env = gym.make("RobotPushMultiDiscrete-v0", directions=4, magnitudes=[1.0])
    table = env.get_wrapper_attr("table")
    for index, (dx, dy) in enumerate(table):
        obs, _ = env.reset(seed=3)
        start = obs[:2].copy()
        for _ in range(3):
            obs, *_ = env.step(index)
        moved = obs[:2] - start
        if index == 0:
            assert np.linalg.norm(moved) < 0.005, moved
        else:
            assert moved @ np.array([dx, dy]) > 0.02 and abs(moved @ np.array([-dy, dx])) < 0.01, (index, moved)


def test_the_table_is_configurable_and_rebuilt_from_the_spec():
    env = gym.make("RobotPushMultiDiscrete-v0", directions=6, magnitudes=(0.2, 0.6, 1.0), stay=False)
    assert env.action_space.n == 18
    again = gym.make(env.spec)
    np.testing.assert_array_equal(again.get_wrapper_attr("table"), env.get_wrapper_attr("table"))
    np.testing.assert_allclose(displacement_table(4, [1.0], stay=False), [[1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-7)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(directions=0), "directions must be a whole number"),
        (dict(directions=2.5), "directions must be a whole number"),
        (dict(magnitudes=[0.0, 1.0]), "magnitudes must be one or more values in \\(0, 1\\]"),
        (dict(magnitudes=[1.5]), "magnitudes must be one or more values in \\(0, 1\\]"),
        (dict(magnitudes=[]), "magnitudes must be one or more values"),
        (dict(magnitudes=[0.5, 0.5]), "must differ"),
    ],
)
def test_bad_tables_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("RobotPushMultiDiscrete-v0", **kwargs)


def test_envs_the_table_does_not_fit_are_refused():
    with pytest.raises(ValueError, match="Box action space of shape \\(2,\\)"):
        DiscreteDisplacements(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="Box action space of shape \\(2,\\)"):
        DiscreteDisplacements(gym.make("CartPole-v1"))


@pytest.mark.parametrize("action", [-1, 17, 1.5, np.array([1, 2]), "3", None])
def test_bad_actions_are_refused_before_the_robot_moves(action):
    env = gym.make("RobotPushMultiDiscrete-v0")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="RobotPushMultiDiscrete takes"):
        env.step(action)
    obs_after, *_ = env.step(0)  # the env still works, and the refused action did not move the arm
    assert np.linalg.norm(obs_after[:2] - obs[:2]) < 0.005


@pytest.mark.parametrize("action", [3, np.int64(3), np.array(3), np.array([3])])
def test_whole_number_actions_of_any_integer_kind_work(action):
    env = gym.make("RobotPushMultiDiscrete-v0")
    env.reset(seed=0)
    env.step(action)


def test_nearest_entry_of_the_table():
    wrapper = DiscreteDisplacements(RobotPushMultiEnv())
    for index, entry in enumerate(wrapper.table):
        assert wrapper.nearest(entry) == index
        assert wrapper.nearest(entry * 1.02 + 0.01) == index
    assert wrapper.nearest(np.array([5.0, 0.0])) == wrapper.nearest(np.array([1.0, 0.0]))  # clipped first
    batch = wrapper.nearest(wrapper.table[[3, 0, 16]])
    assert list(batch) == [3, 0, 16]


def test_the_restricted_expert_pushes_the_ball_to_a_goal():
    env = gym.make("RobotPushMultiDiscrete-v0")
    expert = DiscreteRobotPushMultiExpert(env)
    successes = []
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            action = expert(obs)
            assert env.action_space.contains(action)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes.append(info["is_success"])
    assert np.mean(successes) >= 0.7  # 96% over seeds 0-99 (benchmarks/results/discrete_expert.json)
    with pytest.raises(ValueError, match="no DiscreteDisplacements wrapper"):
        DiscreteRobotPushMultiExpert(gym.make("RobotPushMulti-v0"))


def assert_approves_exactly(env, best, steps, seed):
    """Half the steps take ``best(obs)``, half a random action: the oracle says +1 on exactly the first. Returns the
    best actions seen."""
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    said, bests = [], set()
    for _ in range(steps):
        right = best(obs)
        bests.add(right)
        action = right if rng.random() < 0.5 else int(rng.integers(17))
        obs, _, terminated, truncated, info = env.step(action)
        assert info["feedback"] == (1 if action == right else -1)
        said.append(info["feedback"])
        if terminated or truncated:
            obs, _ = env.reset()
    assert set(said) == {-1, 1}
    return bests


def test_discrete_oracle_approves_exactly_the_experts_action():
    env = DiscreteOracleTeacher(gym.make("RobotPushMultiDiscrete-v0"))
    assert_approves_exactly(env, DiscreteRobotPushMultiExpert(env), steps=60, seed=1)


def test_sparse_discrete_oracle_and_a_continuous_teacher_inside_the_wrapper():
    sparse = SparseFeedback(DiscreteOracleTeacher(gym.make("RobotPushMultiDiscrete-v0")), prob=0.3)
    sparse.reset(seed=0)
    said = [sparse.step(int(i % 17))[4]["feedback"] for i in range(100)]
    assert 0 in said and sum(v != 0 for v in said) in range(10, 60)
    # P+G judges what the robot does: it sits inside the discretizer and sees the continuous displacement.
    pg = DiscreteDisplacements(PushGoalTeacher(gym.make("RobotPushMulti-v0")))
    pg.reset(seed=0)
    assert pg.step(5)[4]["feedback"] in (-1, 0, 1)


def test_the_oracles_refuse_the_other_kind_of_action_space():
    with pytest.raises(ValueError, match="not Discrete"):
        DiscreteOracleTeacher(gym.make("RobotPushMulti-v0"))
    with pytest.raises(ValueError, match="not a Box"):
        OracleTeacher(gym.make("RobotPushMultiDiscrete-v0"))
    with pytest.raises(ValueError, match="only RobotPushMultiDiscrete-v0 has a default"):
        DiscreteOracleTeacher(gym.make("CartPole-v1"))


def test_the_shipped_distilled_oracle_teaches_both_action_spaces(tmp_path):
    """policy="distilled": the trained network shipped for Robot Push Multi, in the continuous oracle as it is and in
    the discrete one mapped to the nearest entry of the env's table; refused elsewhere; a wrong file says so."""
    from sb3_cair.teachers.distilled import DistilledOracle, shipped_oracle

    net = shipped_oracle()
    env = DiscreteOracleTeacher(gym.make("RobotPushMultiReachDiscrete-v0"), policy="distilled")
    table = env.get_wrapper_attr("table")

    def nearest_to_the_net(obs):
        continuous = net(obs)
        assert continuous.shape == (2,) and np.all(np.abs(continuous) <= 1)
        return int(np.argmin(np.linalg.norm(table - continuous, axis=1)))

    assert len(assert_approves_exactly(env, nearest_to_the_net, steps=80, seed=3)) > 1
    continuous_env = OracleTeacher(gym.make("RobotPushMulti-v0"), policy="distilled", tolerance=0.0)
    obs, _ = continuous_env.reset(seed=0)
    assert continuous_env.step(net(obs))[4]["feedback"] == 1  # its own action, exactly
    with pytest.raises(ValueError, match="distilled for Robot Push Multi"):
        OracleTeacher(gym.make("Pendulum-v1"), policy="distilled")
    # Saved and loaded again: the same actions. Another kind of file: a clear error.
    net.save(tmp_path / "copy.pt")
    batch = np.stack([obs, obs * 0.5])
    np.testing.assert_array_equal(DistilledOracle.load(tmp_path / "copy.pt")(batch), net(batch))
    (tmp_path / "notes.pt").write_text("not a network")
    with pytest.raises(ValueError, match="is not a distilled oracle"):
        DistilledOracle.load(tmp_path / "notes.pt")
