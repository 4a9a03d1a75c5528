"""Pieces shared by the learners and the teachers: the feedback contract and the Teach buffers."""
