"""Small Markdown helpers shared by the reference generators (tables with escaped cells)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def cell(text: object) -> str:
    """One table cell: pipes escaped, newlines folded, empty as a dash."""
    out = " ".join(str(text).split()).replace("|", "\\|")
    return out if out else "–"


def code(text: object) -> str:
    """Inline code; a value holding a backtick is fenced with two."""
    s = str(text)
    return f"`` {s} ``" if "`" in s else f"`{s}`"


def table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines.extend("| " + " | ".join(cell(c) for c in row) + " |" for row in rows)
    return "\n".join(lines) + "\n"
