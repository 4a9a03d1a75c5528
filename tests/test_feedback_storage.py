"""What reaches the Teach buffer: only transitions with feedback, reward = feedback, credited to the right step."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

from sb3_cair import CAIR
from tests.conftest import SMALL, InfoEnv, SyntheticTeacher, taught_pendulum


def test_only_feedback_transitions_reach_teach_buffer():
    env = taught_pendulum(silent_every=3)
    model = CAIR("MlpPolicy", env, learning_starts=1000, policy_kwargs=SMALL, seed=0)
    model.learn(300)
    said = np.array(env.said)
    assert len(said) == 300 and model.replay_buffer.size() == 300
    spoken = said[said != 0]
    assert 0 < model.teach_buffer.size() == len(spoken) < 300  # silence is not stored as a reward of 0
    np.testing.assert_array_equal(model.teach_buffer.rewards[: len(spoken), 0], spoken.astype(np.float32))
    # The Teach transitions are the Env transitions that got feedback, in order.
    env_obs = model.replay_buffer.observations[:300, 0][said != 0]
    np.testing.assert_array_equal(model.teach_buffer.observations[: len(spoken), 0], env_obs)
    np.testing.assert_array_equal(
        model.teach_buffer.actions[: len(spoken), 0], model.replay_buffer.actions[:300, 0][said != 0]
    )


def test_per_env_storage_with_two_envs():
    venv = make_vec_env(taught_pendulum, n_envs=2, seed=0, env_kwargs=dict(silent_every=2))
    model = CAIR("MlpPolicy", venv, learning_starts=1000, policy_kwargs=SMALL, seed=0)
    model.learn(200)
    teachers = [venv.envs[i].env for i in range(2)]  # Monitor -> teacher
    assert all(isinstance(t, SyntheticTeacher) for t in teachers)
    said = np.array([t.said for t in teachers])  # (2, 100)
    assert model.teach_buffer.size() == int((said != 0).sum())
    # step by step, env 0's feedback is stored before env 1's
    expected = [said[i, t] for t in range(said.shape[1]) for i in range(2) if said[i, t] != 0]
    np.testing.assert_array_equal(model.teach_buffer.rewards[: len(expected), 0], expected)


def test_delayed_feedback_is_credited_to_the_earlier_transition():
    delay = 3

    # feedback of step t is about the transition of step t - 3: value +1 for even t - 3, -1 for odd.
    def info_fn(t):
        if t <= delay:
            return {"feedback": 0}
        return {"feedback": 1 if (t - delay) % 2 == 0 else -1, "feedback_steps_ago": delay}

    model = CAIR("MlpPolicy", InfoEnv(info_fn), learning_starts=1000, policy_kwargs=SMALL, seed=0)
    model.learn(50)
    n = model.teach_buffer.size()
    assert n == 50 - delay
    # transition k (1-based step k) was taken in observation (k - 1) % 10 / 10 (InfoEnv's obs after k - 1 steps)
    for j in range(n):
        step = j + 1  # the transition this feedback is about
        np.testing.assert_array_equal(model.teach_buffer.observations[j, 0], model.replay_buffer.observations[step - 1, 0])
        assert model.teach_buffer.rewards[j, 0] == (1 if step % 2 == 0 else -1)


def test_credit_window_gives_feedback_to_several_transitions():
    model = CAIR(
        "MlpPolicy",
        InfoEnv(lambda t: {"feedback": 1, "feedback_steps_ago": [1, 2]} if t == 5 else {"feedback": 0}),
        learning_starts=1000,
        policy_kwargs=SMALL,
    )
    model.learn(10)
    assert model.teach_buffer.size() == 2
    np.testing.assert_array_equal(model.teach_buffer.observations[0, 0], model.replay_buffer.observations[3, 0])
    np.testing.assert_array_equal(model.teach_buffer.observations[1, 0], model.replay_buffer.observations[2, 0])


def test_teach_step_trains_only_teach_learner():
    model = CAIR("MlpPolicy", taught_pendulum(), learning_starts=1000, batch_size=32, policy_kwargs=SMALL, seed=0)
    model.learn(100)  # fills both buffers, no training yet
    env_before = [p.clone() for p in model.policy.actor.parameters()] + [p.clone() for p in model.policy.critic.parameters()]
    teach_before = [p.clone() for p in model.teach_actor.parameters()] + [p.clone() for p in model.teach_critic.parameters()]
    with model._teach_learner():
        SAC.train(model, gradient_steps=2, batch_size=32)  # SAC.train on the Teach side only
    env_after = list(model.policy.actor.parameters()) + list(model.policy.critic.parameters())
    teach_after = list(model.teach_actor.parameters()) + list(model.teach_critic.parameters())
    assert all(th.equal(a, b) for a, b in zip(env_before, env_after, strict=True))
    assert any(not th.equal(a, b) for a, b in zip(teach_before, teach_after, strict=True))
    assert model.actor is model.policy.actor and model.replay_buffer.size() == 100  # everything swapped back
    assert model._n_updates == 0 and model._teach_n_updates == 2


def test_teach_waits_for_a_batch_and_then_steps_with_env():
    # feedback on 1 step in 10: Teach reaches a batch of 32 only after 320 steps
    model = CAIR(
        "MlpPolicy",
        InfoEnv(lambda t: {"feedback": 1 if t % 10 == 0 else 0}),
        learning_starts=50,
        batch_size=32,
        policy_kwargs=SMALL,
        seed=0,
    )
    model.learn(200)
    assert model._teach_n_updates == 0 and model._n_updates > 0
    model.learn(300, reset_num_timesteps=False)
    assert model.teach_buffer.size() == 50
    # one Teach gradient step per Env gradient step once Teach had its batch (from step 320 on)
    assert model._teach_n_updates == 500 - 320 + 1


@pytest.mark.parametrize("key", ["feedback", "teacher_says"])
def test_feedback_key_is_configurable(key):
    model = CAIR("MlpPolicy", taught_pendulum(key=key), feedback_key=key, learning_starts=1000, policy_kwargs=SMALL)
    model.learn(30)
    assert model.teach_buffer.size() == 20


def _in_order(buffer, field, size):
    """A full circular buffer's rows, oldest first."""
    values = getattr(buffer, field)[:, 0]
    return np.concatenate([values[buffer.pos :], values[: buffer.pos]])[-size:]


def test_buffers_wrap_around_and_keep_the_newest_transitions():
    """Teach's buffer filled several times over and Env's with optimize_memory_usage: both hold exactly the
    newest transitions, as an independent record of the whole run says."""
    env = taught_pendulum(silent_every=3)
    model = CAIR(
        "MlpPolicy", env, buffer_size=120, teach_buffer_size=50, optimize_memory_usage=True,
        replay_buffer_kwargs=dict(handle_timeout_termination=False), learning_starts=10_000, policy_kwargs=SMALL, seed=0,
    )  # fmt: skip
    record = []  # (obs, action, next_obs, feedback) of every step, kept outside CAIR
    original_step = env.step

    def step(action):
        obs_before = env.unwrapped._get_obs().astype(np.float32)
        next_obs, reward, terminated, truncated, info = original_step(action)
        record.append((obs_before, np.asarray(action, dtype=np.float32), next_obs.astype(np.float32), info["feedback"]))
        return next_obs, reward, terminated, truncated, info

    env.step = step
    model.learn(1_000)
    assert len(record) == 1_000
    spoken = [r for r in record if r[3] != 0]
    assert len(spoken) > 3 * 50 and model.teach_buffer.full
    teach = model.teach_buffer
    np.testing.assert_array_equal(_in_order(teach, "observations", 50), np.stack([r[0] for r in spoken[-50:]]))
    np.testing.assert_array_equal(_in_order(teach, "next_observations", 50), np.stack([r[2] for r in spoken[-50:]]))
    np.testing.assert_array_equal(_in_order(teach, "rewards", 50), np.array([r[3] for r in spoken[-50:]], np.float32))
    assert set(np.unique(teach.rewards)) == {-1.0, 1.0}
    # Env's buffer with optimize_memory_usage keeps one observation per row; the next observation is the next row.
    buffer = model.replay_buffer
    assert buffer.optimize_memory_usage and buffer.full
    kept = buffer.buffer_size - 1  # the row at pos holds the newest next observation, not a transition
    rows = (buffer.pos + 1 + np.arange(kept)) % buffer.buffer_size  # oldest transition first
    np.testing.assert_array_equal(buffer.observations[rows, 0], np.stack([r[0] for r in record[-kept:]]))
    scaled = model.policy.scale_action(np.stack([r[1] for r in record[-kept:]]))  # SAC stores actions in [-1, 1]
    np.testing.assert_allclose(buffer.actions[rows, 0], scaled, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(
        buffer.observations[(rows + 1) % buffer.buffer_size, 0], np.stack([r[2] for r in record[-kept:]])
    )
    sample = buffer.sample(64)  # and what SAC samples from it are real transitions
    pairs = {(r[0].tobytes(), r[2].tobytes()) for r in record}
    for o, no in zip(sample.observations.numpy(), sample.next_observations.numpy(), strict=True):
        assert (o.tobytes(), no.tobytes()) in pairs
