"""Sphinx configuration of the sb3-cair documentation (built by ``.ci/run`` with warnings as errors):

python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

import sb3_cair  # noqa: E402

project = "sb3-cair"
author = "sb3-cair contributors"
release = version = sb3_cair.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode"]
source_suffix = {".md": "markdown"}
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3
exclude_patterns = ["_build", "results/env_learning_report.md"]  # (included by results/env_learning.md)
html_theme = "sphinx_rtd_theme"
html_title = f"sb3-cair {release}"
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"
# SB3's docstrings (inherited by the subclasses documented here) use its own reST roles and references
suppress_warnings = ["ref.ref", "myst.xref_missing"]
nitpicky = False
autodoc_inherit_docstrings = False  # Gymnasium and SB3 docstrings are not written for this reST
copyright = "2026, sb3-cair contributors"
html_static_path = ["_static"]
html_css_files = ["tables.css"]
