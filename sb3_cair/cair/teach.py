"""
Deprecated alias of :mod:`sb3_cair.cair.teach_update` (Teach's update; renamed so that it is not confused with the
``python -m sb3_cair.teach`` command). The trust factors moved to :mod:`sb3_cair.cair.trust_factors`. This alias
goes in the next release.
"""

import warnings

from sb3_cair.cair.teach_update import *  # noqa: F403
from sb3_cair.cair.teach_update import (  # noqa: F401  (the private names the old module had too)
    SET_BY_ENT_COEF,
    SHARED_WITH_TEACH,
    TEACH_COUNTERPARTS,
    TEACH_NOT_PICKLED,
    _PrefixedLogger,
)
from sb3_cair.cair.trust_factors import EngagementTrust, TeacherConsistency  # noqa: F401

warnings.warn(
    "sb3_cair.cair.teach is renamed sb3_cair.cair.teach_update (and its trust factors sb3_cair.cair.trust_factors): "
    "import from there; this alias goes in the next release.",
    DeprecationWarning,
    stacklevel=2,
)
