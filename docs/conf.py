"""Sphinx configuration of the documentation site (``srwbc-viz docs``; docs/architecture.md, "The
documentation site", says why Sphinx).

The pages are Markdown (MyST), moved out of the README; the CLI, configuration and API references are
generated at build time by ``_ext/srwbc_reference.py`` from the argument parser, the parameter schema and
``srwbc_viz.control.__all__``. Built with warnings as errors and nitpicky references (``-W -n``): a broken
internal link, a missing anchor, a missing image or an unresolved ``srwbc_viz`` reference fails the build.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))  # the package of this checkout, not another installed copy

project = "srwbc_viz"
author = "srwbc_viz contributors"
copyright = "2026, srwbc_viz contributors"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "srwbc_reference",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# energy/ holds the measurement scripts of energy.md (shown as files, not pages).
exclude_patterns = ["_build", "energy", "Thumbs.db", ".DS_Store"]

# Internal links: every `[text](page.md#anchor)` must resolve (MyST warns, -W fails); anchors for ## and ###.
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# References: nitpicky for the project's own names. No network at build time (no intersphinx), so references
# to other projects' types (numpy, pinocchio, the standard library) are not checked.
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"^(?!srwbc_viz\b).*")]
# The robot's side (srwbc_viz.config.RobotConfig and srwbc_viz.robot) is outside the API reference: its keys
# are the robot.toml table of own-robot.md. The only srwbc_viz name left unchecked.
nitpick_ignore = [("py:class", "srwbc_viz.config.RobotConfig")]

autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_attr_annotations = True
# Attributes as fields of the class (autodoc documents the members themselves: no duplicate objects).
napoleon_use_ivar = True
# Task's "Class attributes:" (kind, units, options ...) read as a section of fields.
napoleon_custom_sections = [("Class attributes", "params_style")]

html_theme = "furo"
html_title = "srwbc_viz"
html_static_path: list[str] = []

# Keys and values are shown as typed in a TOML file: straight quotes, never typographic ones.
smartquotes = False
