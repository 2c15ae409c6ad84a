"""Sphinx extension of the wmr-drive docs: writes the generated reference pages before the sources are read.

The pages (reference/generated/*.md, git-ignored) come from wmr_drive.tools.docs_ref, which renders
them from the code: the CLI's parser, the config and telemetry schemas, the drivers' frame tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sphinx.application import Sphinx

from wmr_drive.tools.docs_ref import write_pages


def _generate(app: Sphinx) -> None:
    write_pages(Path(app.srcdir) / "reference" / "generated")


def setup(app: Sphinx) -> dict[str, Any]:
    app.connect("builder-inited", _generate)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
