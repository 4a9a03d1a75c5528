"""sb3-cair: learning from a teacher's binary feedback and the environment's reward with Stable-Baselines3."""

import os

from sb3_cair.cair import CAIR, CAIRPolicy, cair_blend
from sb3_cair.common.feedback import FEEDBACK_KEY
from sb3_cair.envs import register_envs
from sb3_cair.tamer import DQNTAMER, DeepTAMER

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as file_handler:
    __version__ = file_handler.read().strip()

register_envs()

__all__ = ["CAIR", "DQNTAMER", "FEEDBACK_KEY", "CAIRPolicy", "DeepTAMER", "__version__", "cair_blend"]
