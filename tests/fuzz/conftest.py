"""Hypothesis keeps its caches (constants, unicode tables) in the system temp folder, not the work tree."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis.configuration import set_hypothesis_home_dir

set_hypothesis_home_dir(str(Path(tempfile.gettempdir()) / "wmr-drive-hypothesis"))
