from sb3_cair.cair.cair import CAIR
from sb3_cair.cair.policies import CAIRPolicy, CnnPolicy, ExportableBlend, MlpPolicy, MultiInputPolicy, cair_blend

__all__ = ["CAIR", "CAIRPolicy", "CnnPolicy", "ExportableBlend", "MlpPolicy", "MultiInputPolicy", "cair_blend"]
