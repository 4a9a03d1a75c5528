"""
The oracle teacher: a trained (or scripted) policy that approves of actions close to its own.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_cair.common.feedback import FEEDBACK_KEY
from sb3_cair.teachers.base import Teacher

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

PolicyLike = Any  # an SB3 model (has .predict), a path to a saved one, or a callable obs -> action


#: The algorithms a saved oracle may come from, by ``algo`` name, as "module:Class" (imported only when asked, so that
#: the teachers depend on no learner's code)
_ALGORITHMS = {
    "cair": "sb3_cair.cair:CAIR",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "dqn": "stable_baselines3:DQN",
}


def _load_policy(path: str, algo: str | type[BaseAlgorithm] | None) -> Any:
    from sb3_cair.common.checkpoints import algorithm_class

    if not os.path.exists(path) and not os.path.exists(path + ".zip"):
        raise ValueError(f"OracleTeacher: no saved model at {path!r}.")
    if isinstance(algo, type):
        return algo.load(path, device="cpu")
    if algo is not None and algo.lower() not in _ALGORITHMS:
        raise ValueError(
            f"OracleTeacher: unknown algo {algo!r}; one of {sorted(_ALGORITHMS)}, or the algorithm's class itself."
        )
    errors = []
    for name in [algo.lower()] if algo else list(_ALGORITHMS):
        try:
            return algorithm_class(_ALGORITHMS[name]).load(path, device="cpu")
        except Exception as error:
            errors.append(f"{name}: {type(error).__name__}: {error}"[:200])
    raise ValueError(f"OracleTeacher: could not load {path!r} as any of {sorted(_ALGORITHMS)}:\n" + "\n".join(errors))


def _shipped_or_saved(env: gym.Env, policy: str, algo: str | type[BaseAlgorithm] | None) -> Any:
    """``"distilled"``: the shipped distilled oracle (Robot Push Multi only); else a saved SB3 model's path."""
    from sb3_cair.teachers.distilled import DISTILLED, shipped_oracle

    if policy != DISTILLED:
        return _load_policy(policy, algo)
    if not callable(getattr(env.unwrapped, "push_state", None)):
        raise ValueError(
            f"policy={DISTILLED!r} is the oracle network distilled for Robot Push Multi, not for "
            f"{env.spec.id if env.spec else env}: pass a policy of that task's own."
        )
    return shipped_oracle()


def _default_policy(env: gym.Env) -> Any:
    if callable(getattr(env.unwrapped, "push_state", None)) and isinstance(env.observation_space, gym.spaces.Box):
        from sb3_cair.envs.expert import RobotPushMultiExpert

        return RobotPushMultiExpert()
    raise ValueError(
        "OracleTeacher needs a policy (an SB3 model, a path to a saved one, or a callable obs -> action); "
        f"only RobotPushMulti-v0 has a default one (its scripted expert), not {env.spec.id if env.spec else env}."
    )


class OracleTeacher(Teacher):
    """
    +1 when the learner's action is within ``tolerance`` of the oracle's action in the same state, else -1.

    Actions are compared in the normalized space (the action bounds mapped to [-1, 1]), dimension by
    dimension: the action is approved when ``max_i |a_i - a*_i| <= tolerance``. The default 0.2 is a tenth of
    the range of each dimension. With feedback on every step this is the paper's "superhuman" oracle;
    composed with :class:`~sb3_cair.teachers.SparseFeedback` it is a sparse one.

    :param env: the environment to teach on
    :param policy: an SB3 model (anything with ``predict(obs, deterministic=True)``), a path to a saved SB3 model,
        or a callable ``obs -> action``. ``None`` uses the task's scripted expert (Robot Push Multi only);
        ``"distilled"`` the trained network shipped for Robot Push Multi (:mod:`sb3_cair.teachers.distilled`). A
        saved model is a zip archive that holds pickles, loaded with SB3's ``load``: load only files you trust.
    :param tolerance: largest per-dimension gap (normalized units) still approved
    :param algo: when ``policy`` is a path: the algorithm that saved it, by name (``"sac"``, ``"td3"``, ``"cair"``,
        ``"ddpg"``) or as its class (any SB3 algorithm); ``None`` tries the named ones in turn
    :param key: the ``info`` key to write
    """

    def __init__(
        self,
        env: gym.Env,
        policy: PolicyLike = None,
        tolerance: float = 0.2,
        algo: str | type[BaseAlgorithm] | None = None,
        key: str = FEEDBACK_KEY,
    ):
        if not isinstance(env.action_space, gym.spaces.Box):
            raise ValueError(
                f"OracleTeacher compares continuous actions: the env's action space {env.action_space} is not a Box."
            )
        if not tolerance >= 0:
            raise ValueError(f"tolerance must be >= 0 (normalized action units), got {tolerance!r}.")
        gym.utils.RecordConstructorArgs.__init__(
            self, policy=policy, tolerance=tolerance, algo=algo, key=key, _disable_deepcopy=True
        )
        super().__init__(env, key=key)
        if policy is None:
            policy = _default_policy(env)
        elif isinstance(policy, (str, os.PathLike)):
            policy = _shipped_or_saved(env, os.fspath(policy), algo)
        policy_space = getattr(policy, "action_space", None)
        if policy_space is not None and (
            not isinstance(policy_space, gym.spaces.Box)
            or policy_space.shape != env.action_space.shape
            or not np.allclose(policy_space.low, env.action_space.low)
            or not np.allclose(policy_space.high, env.action_space.high)
        ):
            raise ValueError(f"The oracle's action space {policy_space} differs from the env's {env.action_space}.")
        if not (callable(getattr(policy, "predict", None)) or callable(policy)):
            raise ValueError(f"OracleTeacher's policy must have predict() or be callable obs -> action, got {policy!r}.")
        self.policy = policy
        self.tolerance = float(tolerance)
        self._low, self._high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)

    def oracle_action(self, obs: Any) -> np.ndarray:
        """The oracle's (deterministic) action in ``obs``, in the env's units."""
        predict: Callable | None = getattr(self.policy, "predict", None)
        action = predict(obs, deterministic=True)[0] if callable(predict) else self.policy(obs)
        action = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        return action

    def normalize(self, action: Any) -> np.ndarray:
        """An action mapped from the env's bounds to [-1, 1] (clipped to the bounds first)."""
        action = np.clip(np.asarray(action, dtype=np.float64), self._low, self._high)
        return 2.0 * (action - self._low) / (self._high - self._low) - 1.0

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        gap = np.abs(self.normalize(action) - self.normalize(self.oracle_action(obs)))
        return 1 if gap.max() <= self.tolerance else -1


class DiscreteOracleTeacher(Teacher):
    """
    The perfect oracle of a discrete task: +1 when the learner's action is the one the oracle takes in the same
    state, else -1 (DQN-TAMER's "perfect oracle"). On every step it is the paper's "TAMER Superhuman"; composed
    with :class:`~sb3_cair.teachers.SparseFeedback` it speaks at a person's rate.

    :param env: a discrete-action environment (e.g. ``RobotPushMultiDiscrete-v0``), outside its action wrapper
    :param policy: an SB3 model with ``predict(obs, deterministic=True)``, a path to a saved one, or a callable
        ``obs -> action`` giving the oracle's discrete action, or a continuous one (an array of more than one number),
        which is mapped to the nearest entry of the env's action table. ``None``: on Robot Push Multi's discrete
        ids, the scripted expert restricted to the env's action table
        (:class:`~sb3_cair.envs.discrete.DiscreteRobotPushMultiExpert`); ``"distilled"``: the trained network
        shipped for Robot Push Multi (:mod:`sb3_cair.teachers.distilled`), its action mapped the same way
    :param algo: when ``policy`` is a path: the algorithm that saved it, by name (``"dqn"``, ...) or as its class
    :param key: the ``info`` key to write
    """

    def __init__(
        self, env: gym.Env, policy: PolicyLike = None, algo: str | type[BaseAlgorithm] | None = None, key: str = FEEDBACK_KEY
    ):
        if not isinstance(env.action_space, gym.spaces.Discrete):
            raise ValueError(
                f"DiscreteOracleTeacher compares discrete actions: the env's action space {env.action_space} is not "
                "Discrete (OracleTeacher is the continuous one)."
            )
        gym.utils.RecordConstructorArgs.__init__(self, policy=policy, algo=algo, key=key, _disable_deepcopy=True)
        super().__init__(env, key=key)
        if isinstance(policy, (str, os.PathLike)):
            policy = _shipped_or_saved(env, os.fspath(policy), algo)
        if policy is None:
            from sb3_cair.envs.discrete import DiscreteRobotPushMultiExpert

            try:
                policy = DiscreteRobotPushMultiExpert(env)
            except ValueError:
                raise ValueError(
                    "DiscreteOracleTeacher needs a policy (an SB3 model or a callable obs -> action); only "
                    f"RobotPushMultiDiscrete-v0 has a default one, not {env.spec.id if env.spec else env}."
                ) from None
        if not (callable(getattr(policy, "predict", None)) or callable(policy)):
            raise ValueError(f"DiscreteOracleTeacher's policy must have predict() or be callable, got {policy!r}.")
        self.policy = policy
        self._table: Any = None  # the env's action table, found when a continuous policy first needs it

    def oracle_action(self, obs: Any) -> int:
        """The oracle's discrete action in ``obs``."""
        predict: Callable | None = getattr(self.policy, "predict", None)
        action = np.asarray(predict(obs, deterministic=True)[0] if callable(predict) else self.policy(obs))
        if action.size > 1:  # a continuous policy's action: the nearest entry of the env's table
            if self._table is None:
                from sb3_cair.envs.discrete import _find_discretizer

                self._table = _find_discretizer(self.env)
            return int(self._table.nearest(action.reshape(-1)))
        return int(action.reshape(()))

    def feedback(
        self, obs: Any, action: Any, reward: SupportsFloat, next_obs: Any, terminated: bool, info: dict[str, Any]
    ) -> int:
        return 1 if int(np.asarray(action).reshape(())) == self.oracle_action(obs) else -1
