"""Generators of the documentation's reference pages, run by the docs build (docs/_ext/wmr_docs.py).

Each module renders one Markdown page from the code it documents, so the page cannot drift from it:
`cli_ref` (the argparse parser of wmr_drive.cli), `config_ref` (the msgspec config schema),
`zenoh_ref` (the telemetry schema's key space and payloads), `can_ref` (the drivers' frame tables)
and `state_ref` (the daemon's state machine). Layering: a tool, imported by nothing but cli; it
imports the config, cli, telemetry and drivers packages it reads, and nothing imports it but the
docs build and the tests. `write_pages(folder)` writes them all (docs/building-docs.md).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from wmr_drive.tools.docs_ref import can_ref, cli_ref, config_ref, state_ref, zenoh_ref

PAGES: dict[str, Callable[[], str]] = {
    "cli": cli_ref.render,
    "config": config_ref.render,
    "zenoh": zenoh_ref.render,
    "can": can_ref.render,
    "state-machine": state_ref.render,
}
# Pictures beside the pages, by file name.
FILES: dict[str, Callable[[], str]] = {state_ref.SVG_NAME: state_ref.svg}


def write_pages(folder: Path) -> list[Path]:
    """Write every reference page as folder/<name>.md; a page whose text is unchanged is not rewritten
    (Sphinx would rebuild it)."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for filename, render in [*((f"{name}.md", r) for name, r in PAGES.items()), *FILES.items()]:
        path = folder / filename
        text = render()
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
        written.append(path)
    return written
