"""Learning beside acting (sb3_cair.human.concurrent): the same updates, off the acting thread."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from sb3_cair import CAIR
from sb3_cair.human import FeedbackSource, HumanTeacher
from sb3_cair.human.concurrent import LOGGER_METHODS, ConcurrentLearner, default_updates_per_step
from tests.test_human import TINY, Ticker


def silent_ticker() -> HumanTeacher:
    """Ticker behind a HumanTeacher that nobody presses (feedback 0 every step), unpaced."""
    return HumanTeacher(Ticker(), FeedbackSource(steps_per_second=60), sleep=lambda seconds: None)


class StepTimes(BaseCallback):
    def __init__(self):
        super().__init__()
        self.times: list[float] = []

    def _on_step(self) -> bool:
        self.times.append(time.perf_counter())
        return True


def _params(model_or_policy) -> th.Tensor:
    policy = getattr(model_or_policy, "policy", model_or_policy)
    return th.cat([p.detach().flatten().clone() for p in policy.parameters()])


class HookSeen(BaseCallback):
    """Records, at each step, the per-step hook the model's instance holds (ConcurrentLearner's locked one, or none)."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def _on_step(self) -> bool:
        self.seen.append(self.model.__dict__.get("_on_step"))
        return True


def test_the_learner_makes_the_updates_owed_and_leaves_the_model_as_it_was(tmp_path):
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0)
    before = _params(model)
    learner = ConcurrentLearner(model)
    assert learner.updates_per_step == 1.0 == default_updates_per_step(model)
    steps = StepTimes()
    hooks = HookSeen()
    learner.learn(250, callback=[steps, hooks])
    assert hooks.seen == [None] * 250  # SAC's loop has no per-step hook to lock: the actor never waits for one
    stats = learner.stats()
    assert len(steps.times) == 250 and model.num_timesteps == 250
    # Never more than owed (one per step after learning_starts; unpaced, the steps outrun the updates).
    assert 0 < stats["updates"] <= 200 and stats["updates"] == model._n_updates and stats["publications"] >= 1
    # The actor acted from its own copy, into which the learner's weights were published.
    assert learner.acting_policy is not model.policy and not th.equal(_params(learner.acting_policy), before)
    assert stats["steps_learning"] == 200 and stats["updates_per_step"] == pytest.approx(stats["updates"] / 200)
    assert not th.equal(before, _params(model))
    assert model.gradient_steps == 1 and not any(name in model.logger.__dict__ for name in LOGGER_METHODS)
    model.save(tmp_path / "model")
    loaded = CAIR.load(tmp_path / "model")
    assert th.equal(_params(loaded), _params(model)) and loaded.gradient_steps == 1


def test_the_learner_gives_way_while_the_actor_is_late():
    # A late actor (HumanTeacher.lagging) gets the interpreter: the learner makes no update until it catches up.
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0)
    late = {"now": True}
    learner = ConcurrentLearner(model, actor_late=lambda: late["now"], min_share=0.0)

    class CatchUp(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == 150:
                late["now"] = False  # caught up: the updates owed since step 50 are made from here
            elif self.num_timesteps < 150:
                time.sleep(0.002)  # room for the learner, which must not take it
                assert learner.updates == 0
            return True

    learner.learn(400, callback=CatchUp())
    stats = learner.stats()
    assert stats["gave_way"] > 0 and 0 < stats["updates"] <= 350


def test_a_learner_that_gives_way_keeps_its_minimum_share():
    # An actor late all the time (a machine too slow for the pace) still gets a learner: min_share of the updates.
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0)
    learner = ConcurrentLearner(model, actor_late=lambda: True, min_share=0.2)

    class Slow(BaseCallback):
        def _on_step(self) -> bool:
            time.sleep(0.003)
            return True

    learner.learn(450, callback=Slow())
    stats = learner.stats()
    assert stats["gave_way"] > 0 and 0.15 * 400 <= stats["updates"] <= 0.2 * 400 + 1
    with pytest.raises(ValueError, match="min_share"):
        ConcurrentLearner(model, min_share=1.5)


def test_holding_the_updates_slows_the_robot_instead_and_the_page_can_switch_it():
    # The same late actor: with hold="updates" the learner never gives way and the acting thread waits after each step
    # until at most one owed update is left, so the session ends with every update it asked for.
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0)
    learner = ConcurrentLearner(model, actor_late=lambda: True, min_share=0.2, hold="updates")
    learner.learn(450)
    stats = learner.stats()
    assert stats["gave_way"] == 0 and stats["updates"] >= 400 - 1 and stats["held_for_updates_seconds"] > 0
    # a function says which, read at every step (the page's choice): the pace from step 250 on
    source = FeedbackSource(hold="updates")
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0)
    learner = ConcurrentLearner(model, actor_late=lambda: True, min_share=0.2, hold=lambda: source.hold)

    class Switch(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == 250:
                source.set_hold("pace", "page")
                self.updates_then = learner.updates
            return True

    switch = Switch()
    learner.learn(450, callback=switch)
    assert switch.updates_then >= 200 - 2 and learner.stats()["gave_way"] > 0  # (read before this step's wait)
    assert [(c.kind, c.value) for c in source.take_events()] == [("hold", "pace")]
    with pytest.raises(ValueError, match="hold must be"):
        ConcurrentLearner(model, hold="both")
    with pytest.raises(ValueError, match="hold must be one of"):
        source.set_hold("both")


def test_the_robot_waits_for_one_update_not_for_a_batch_of_them():
    """64 updates every 64 steps (BipedalWalker's entry): inline, a step waits for all 64; here for none."""
    intervals = {}
    for concurrent in (False, True):
        model = SAC(
            "MlpPolicy",
            "Pendulum-v1",
            learning_starts=64,
            batch_size=16,
            train_freq=64,
            gradient_steps=64,
            policy_kwargs=dict(TINY),
            seed=0,
        )  # fmt: skip  (SB3 writes use_sde into the dict it is given)
        train = model.train

        def slow_train(gradient_steps: int, batch_size: int = 64, train=train) -> None:
            for _ in range(gradient_steps):
                time.sleep(0.01)  # an update of a larger net on a small CPU
                train(gradient_steps=1, batch_size=batch_size)

        model.train = slow_train  # type: ignore[method-assign]
        steps = StepTimes()
        learner = ConcurrentLearner(model) if concurrent else None
        (learner or model).learn(320, callback=steps)
        intervals[concurrent] = np.diff(steps.times)
        if learner is not None:
            stats = learner.stats()
            assert stats["updates_per_step_asked"] == 1.0 and stats["updates"] > 0
        del model.train
    # Inline, three steps (after steps 128, 192 and 256) waited 64 updates each, over 0.64 s; concurrently no step
    # waited for them.
    assert np.sort(intervals[False])[-3] > 0.6
    assert intervals[True].max() < np.sort(intervals[False])[-3] / 4


def test_a_failing_learner_stops_training_with_its_error():
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=20, batch_size=8, policy_kwargs=TINY, seed=0)

    def broken(gradient_steps: int, batch_size: int = 64) -> None:
        raise FloatingPointError("a NaN in the critic")

    model.train = broken  # type: ignore[method-assign]
    with pytest.raises(RuntimeError, match=r"learner thread failed.*NaN in the critic"):
        ConcurrentLearner(model).learn(10_000)
    assert model.num_timesteps < 10_000 and model.gradient_steps == 1


def test_bad_learner_settings_are_refused():
    from stable_baselines3 import PPO

    with pytest.raises(ValueError, match="off-policy"):
        ConcurrentLearner(PPO("MlpPolicy", "Pendulum-v1", n_steps=64))
    model = CAIR("MlpPolicy", silent_ticker(), policy_kwargs=TINY)
    for bad in (0, -1, True, "1"):
        with pytest.raises(ValueError, match="updates_per_step"):
            ConcurrentLearner(model, updates_per_step=bad)


def test_dqn_tamer_acts_epsilon_greedy_from_the_acting_copy():
    import gymnasium as gym

    from sb3_cair import DQNTAMER
    from sb3_cair.teachers import CallableTeacher

    env = CallableTeacher(gym.make("CartPole-v1"), lambda o, a, r, no, t, i: 1 if abs(no[2]) < 0.05 else -1)
    model = DQNTAMER("MlpPolicy", env, learning_starts=50, batch_size=16, policy_kwargs=TINY, seed=0,
                     exploration_fraction=0.5)  # fmt: skip
    learner = ConcurrentLearner(model)
    hooks = HookSeen()  # DQN's per-step hook (target network, H's updates) runs under the learner's lock
    learner.learn(400, callback=hooks)
    assert learner.stats()["updates"] > 0 and model.num_timesteps == 400
    assert len(hooks.seen) == 400 and all(h is not None and h.__name__ == "locked_on_step" for h in hooks.seen)
    assert model.exploration_rate < 1.0 and "predict" not in model.__dict__ and "_on_step" not in model.__dict__
    assert model.predict(env.observation_space.sample(), deterministic=True)[0] in (0, 1)


def test_a_live_session_stops_at_its_step_count_whatever_the_entrys_train_freq():
    model = CAIR("MlpPolicy", silent_ticker(), learning_starts=20, batch_size=16, train_freq=16, gradient_steps=16,
                 policy_kwargs=TINY, seed=0)  # fmt: skip
    learner = ConcurrentLearner(model)
    assert learner.updates_per_step == 1.0  # the entry's ratio, read before collecting one step at a time
    learner.learn(70)  # not a multiple of 16: SB3's own loop would collect to 80
    assert model.num_timesteps == 70 and model.train_freq.frequency == 16 and model.gradient_steps == 16
