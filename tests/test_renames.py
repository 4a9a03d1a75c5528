"""Old import paths and names keep working for one release, each with a DeprecationWarning that names the new one."""

import importlib
import pickle
import sys

import pytest

from sb3_cair.common.buffers import CAIRReplayBuffers, FeedbackLearnerBuffers


def test_teachs_update_module_under_its_old_name_warns_and_works():
    sys.modules.pop("sb3_cair.cair.teach", None)
    with pytest.warns(DeprecationWarning, match="sb3_cair.cair.teach_update"):
        old = importlib.import_module("sb3_cair.cair.teach")
    from sb3_cair.cair import teach_update, trust_factors

    assert old.TeachSchedule is teach_update.TeachSchedule and old.TEACH_COUNTERPARTS is teach_update.TEACH_COUNTERPARTS
    assert old.EngagementTrust is trust_factors.EngagementTrust and old.TeacherConsistency is trust_factors.TeacherConsistency


def test_buffer_files_written_before_the_rename_load_with_their_feedback_buffer(tmp_path):
    assert CAIRReplayBuffers is FeedbackLearnerBuffers  # the class name older pickles carry
    buffers = FeedbackLearnerBuffers(env="reward buffer", feedback="feedback buffer", algo="CAIR")  # type: ignore[arg-type]
    state = dict(buffers.__dict__)
    state["teach"] = state.pop("feedback")  # as a 0.1 file holds it
    old = FeedbackLearnerBuffers.__new__(FeedbackLearnerBuffers)
    old.__setstate__(state)
    assert (
        old.feedback == "feedback buffer" and old.env == "reward buffer" and not hasattr(old, "__dict__")
    ) or "teach" not in old.__dict__
    assert pickle.loads(pickle.dumps(buffers)).feedback == "feedback buffer"
    with pytest.warns(DeprecationWarning, match="renamed feedback"):
        assert old.teach == "feedback buffer"
