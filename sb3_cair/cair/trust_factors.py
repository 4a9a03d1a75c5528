"""
Factors on CAIR's trust in Teach (not in the paper, off by default; measured in the results' "What was tried", where
neither beats the paper's blend): the teacher's engagement (``engagement_window``) and Policy Shaping's consistency
of the teacher with Env's critic (``consistency_prior``). Each gives a number in [0, 1] that the policy multiplies
the trust by (``CAIRPolicy.engagement_scale``, ``consistency_scale``).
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
