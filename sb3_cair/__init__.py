"""sb3-cair: learning from a teacher's binary feedback and the environment's reward with Stable-Baselines3.

Importing the package registers the tasks with Gymnasium. The learners (:class:`CAIR`, :class:`DQNTAMER`,
:class:`DeepTAMER`, and with them PyTorch and Stable-Baselines3) are imported on first use, so that ``import
sb3_cair`` (for ``gym.make``) and the command lines' argument checks take a fraction of a second.
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING, Any

from sb3_cair.common.feedback import FEEDBACK_KEY
from sb3_cair.envs import register_envs

if TYPE_CHECKING:
    from sb3_cair.cair import CAIR, CAIRPolicy, cair_blend
    from sb3_cair.tamer import DQNTAMER, DeepTAMER

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as file_handler:
    __version__ = file_handler.read().strip()

register_envs()

_LAZY = {"CAIR": "sb3_cair.cair", "CAIRPolicy": "sb3_cair.cair", "cair_blend": "sb3_cair.cair",
         "DQNTAMER": "sb3_cair.tamer", "DeepTAMER": "sb3_cair.tamer"}  # fmt: skip


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = ["CAIR", "DQNTAMER", "FEEDBACK_KEY", "CAIRPolicy", "DeepTAMER", "__version__", "cair_blend"]
