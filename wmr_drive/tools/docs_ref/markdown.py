"""Small Markdown helpers shared by the reference generators (tables with escaped cells)."""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

_CODE_SPAN = re.compile(r"(`+)(.+?)\1")


def prose(text: str) -> str:
    """Text from the code made safe for Markdown: `<prefix>` outside code spans would be raw HTML."""
    out, last = [], 0
    for m in _CODE_SPAN.finditer(text):
        out.append(text[last:m.start()].replace("<", "\\<"))
        out.append(m.group(0))
        last = m.end()
    out.append(text[last:].replace("<", "\\<"))
    return "".join(out)


def cell(text: object) -> str:
    """One table cell: pipes escaped, newlines folded, empty as a dash."""
    out = prose(" ".join(str(text).split())).replace("|", "\\|")
    return out if out else "–"


def code(text: object) -> str:
    """Inline code; a value holding a backtick is fenced with two."""
    s = str(text)
    return f"`` {s} ``" if "`" in s else f"`{s}`"


def table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines.extend("| " + " | ".join(cell(c) for c in row) + " |" for row in rows)
    return "\n".join(lines) + "\n"
