"""Sphinx configuration of the documentation site (`make docs`; docs/building-docs.md says why Sphinx).

The pages are the Markdown files beside this one (MyST); the references under reference/generated/
are written at build time from the code by wmr_drive.tools.docs_ref (docs/_ext/wmr_docs.py), so
they cannot drift from it. The build is offline and strict: `make docs` runs it with -W -n.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE / "_ext"))
sys.path.insert(0, str(_HERE.parent))  # the checkout's own packages, whatever venv builds the site

project = "wmr-drive"
author = "the wmr-drive developers"
copyright = "the wmr-drive developers"

extensions = ["myst_parser", "wmr_docs"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**/_build", "_ext"]

# Every heading up to ### gets an anchor: links such as drives.md#1-odrive-cansimple resolve,
# and a link to a missing one is a warning (an error under -W).
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence", "deflist"]

html_theme = "furo"
html_title = "wmr-drive"
html_static_path = ["_static"]
html_css_files = ["wmr.css"]
html_copy_source = False
html_show_sourcelink = False
# No request leaves the machine: no web fonts, no external scripts.
html_theme_options = {"navigation_with_keys": True}

nitpicky = True
# `--set` stays two hyphens (no en dash) and quotes stay straight: the pages show commands to type.
smartquotes = False
