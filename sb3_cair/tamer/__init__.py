"""Deep TAMER and DQN-TAMER: discrete-action learners of a teacher's feedback, beside CAIR."""

from sb3_cair.tamer.dqn_tamer import DQNTAMER, DeepTAMER
from sb3_cair.tamer.policies import TAMERPolicy

__all__ = ["DQNTAMER", "DeepTAMER", "TAMERPolicy"]
