"""
Factors on CAIR's trust in Teach (not in the paper, off by default; measured in the results' "What was tried"): the
teacher's engagement (``engagement_window``), Policy Shaping's consistency of the teacher with Env's critic
(``consistency_prior``), and the outcomes of Env's own training episodes against the blend's (``outcome_window``).
Each gives a number in [0, 1] that the policy multiplies the trust by (``CAIRPolicy.engagement_scale``,
``consistency_scale``, ``outcome_scale``).
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np
import torch as th

from sb3_cair.cair.policies import twin_advantage

if TYPE_CHECKING:
    from sb3_cair.cair.cair import CAIR


class EngagementTrust:
    """
    The trust's engagement factor (``engagement_window``): ``min(1, r_w / r)``, with ``r_w`` the share of the last
    ``window`` steps that carried feedback and ``r`` that share since the teacher first spoke (1 until then).
    """

    def __init__(self, window: int) -> None:
        self.recent: deque[bool] = deque(maxlen=window)
        self.recent_spoken = 0  # how many of ``recent`` carried feedback
        self.steps = 0  # steps since the teacher first spoke
        self.spoken = 0  # ... and those that carried feedback

    def update(self, spoke: list[bool]) -> float:
        """Take one step's "carried feedback?" per environment; the factor after it."""
        for flag in spoke:
            if flag or self.steps > 0:
                self.steps += 1
                self.spoken += int(flag)
                if len(self.recent) == self.recent.maxlen:  # the oldest step leaves the window
                    self.recent_spoken -= int(self.recent[0])
                self.recent.append(flag)
                self.recent_spoken += int(flag)
        return self.factor

    @property
    def factor(self) -> float:
        if self.steps == 0:
            return 1.0
        return min(1.0, self.recent_spoken / len(self.recent) / (self.spoken / self.steps))


class TeacherConsistency:
    """
    Policy Shaping's consistency C (Griffith et al. 2013), estimated online (``consistency_prior``): how often the
    teacher's feedback agrees with the sign of Env's advantage ``A = Q_env(s, a) - Q_env(s, pi_env(s))`` on the
    same transitions. Each feedback transition is judged once, by Env's critic of the update after it arrived, and
    counted only where the critic is sure of the sign (``|A|`` above its twin critics' spread there), so that an
    untrained critic counts nothing. ``C = (agreed + prior) / (counted + prior)``: it starts at 1 (``prior``
    virtual agreeing transitions) and falls as a sure critic disagrees. The trust is scaled by ``max(0, 2C - 1)``:
    a teacher that agrees with Env no more often than chance (``C = 1/2``) gets none.
    """

    def __init__(self, prior: float) -> None:
        self.prior = float(prior)
        self.judged = 0  # feedback transitions judged so far (the Teach schedule's count when last looked)
        self.counted = 0
        self.agreed = 0

    @property
    def consistency(self) -> float:
        return (self.agreed + self.prior) / (self.counted + self.prior)

    @property
    def scale(self) -> float:
        return max(0.0, 2.0 * self.consistency - 1.0)

    def update(self, model: CAIR) -> float:
        """Judge the feedback transitions stored since the last call; the trust's factor after them."""
        buffer = model.teach_buffer
        new = min(model._teach_schedule.added - self.judged, buffer.size())
        self.judged = model._teach_schedule.added
        if new <= 0:
            return self.scale
        indices = (buffer.pos - 1 - np.arange(new)) % buffer.buffer_size
        data = buffer._get_samples(indices, env=model._vec_normalize_env)
        with th.no_grad():
            env_action = model.actor(data.observations, deterministic=True)
        advantage, spread = twin_advantage(model.critic, data.observations, data.actions, env_action)
        advantage, spread = advantage.flatten(), spread.flatten()
        sure = advantage.abs() > spread
        agree = th.sign(advantage) == th.sign(data.rewards.flatten())
        self.counted += int(sure.sum())
        self.agreed += int((sure & agree).sum())
        return self.scale


class OutcomeHandover:
    """
    The trust's factor from what Env's actor achieves on its own (``outcome_window``, with ``env_episode_share > 0``):
    the returns of the training episodes Env's actor acted alone are compared, block by block, with those of the
    episodes the blend acted, as Jump-Start RL moves its guide's horizon by the learner's own success (Uchendu et al.,
    ICML 2023). A block closes when Env has acted ``window`` episodes in it; Welch's statistic
    ``z = (mean_env - mean_blend) / sqrt(var_env / n_env + var_blend / n_blend)`` then moves the factor one stage
    down the ladder ``1, 1/2, 1/4, 0`` where ``z > 1.645`` (Env's episodes better, one-sided 5%), one stage up where
    ``z < -1.645`` (the blend's better), and leaves it otherwise; the next block starts empty, so that no episode is
    tested twice. The factor starts at 1 (the paper's blend) and only evidence from the episodes moves it: a critic
    plays no part, so an untrained or diverged one cannot hand control over.

    :param window: how many of Env's episodes a block needs (at least 2)
    :param n_envs: how many environments are collected from
    """

    LADDER = (1.0, 0.5, 0.25, 0.0)
    Z = 1.645

    def __init__(self, window: int, n_envs: int) -> None:
        self.window = int(window)
        self.stage = 0
        self.returns = np.zeros(n_envs)  # the running return of each environment's current episode
        self.env_returns: list[float] = []  # the block's episodes, by who acted them
        self.blend_returns: list[float] = []
        self.blocks = 0  # blocks closed so far
        self.last_z = float("nan")  # the statistic of the last block

    @property
    def scale(self) -> float:
        return self.LADDER[self.stage]

    def update(self, rewards: np.ndarray, dones: np.ndarray, env_acted: np.ndarray) -> float:
        """Take one step's rewards and ends per environment, and which environments' episodes Env acted alone (as
        they were during this step); the factor after it."""
        self.returns += np.asarray(rewards, dtype=float).reshape(-1)
        for index in np.flatnonzero(dones):
            (self.env_returns if env_acted[index] else self.blend_returns).append(float(self.returns[index]))
            self.returns[index] = 0.0
        if len(self.env_returns) >= self.window and len(self.blend_returns) >= 2:
            self._close_block()
        return self.scale

    def _close_block(self) -> None:
        env, blend = np.asarray(self.env_returns), np.asarray(self.blend_returns)
        spread = np.sqrt(env.var(ddof=1) / len(env) + blend.var(ddof=1) / len(blend))
        gap = env.mean() - blend.mean()
        self.last_z = float(gap / spread) if spread > 0 else float(np.sign(gap) * np.inf)
        if self.last_z > self.Z:
            self.stage = min(self.stage + 1, len(self.LADDER) - 1)
        elif self.last_z < -self.Z:
            self.stage = max(self.stage - 1, 0)
        self.env_returns, self.blend_returns = [], []
        self.blocks += 1
