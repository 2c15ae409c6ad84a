"""docs/troubleshooting.md quotes the daemon's messages: each one must still be a message of the code.

The page's tables start each row with the message in a code span, its variable parts written as
placeholders (`WHEEL`, `ERROR`, numbers of an example, `...`). The message is cut at those
placeholders, and every piece of it must occur in a string literal of wmr_drive/ or drivers/
(f-strings with their fields as gaps, implicitly joined literals as one), so a reworded or
removed message fails here instead of leaving the page describing a text nobody sees.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "troubleshooting.md"
GAP = "\x00"  # where an f-string field stands in a rendered literal

# The page's placeholders (its intro names them), example numbers and elisions.
_PLACEHOLDER = re.compile(
    r"^config error: "  # the prefix cli/main.py puts before every ConfigError
    r"|\.\.\.|\{\.\.\.\}|<prefix>|'[A-Z]'"
    r"|0x[0-9A-Fa-f]+\b|0xCODE"
    r"|\b(?:KEY\.PATH|WHEEL|ERROR|NAMES?|TEXT|PATH|FILE|PORT|HOST|CAUSE|BAUD|CODE|[A-Z])\b"
    r"|\b(?:STARTING|IDLE|TRACKING|TELEOP|FAULT|ESTOP|STOPPING|SIG[A-Z]+)\b"  # a state or signal named
    r"|[-+]?\d+(?:\.\d+)?"
    r"|: |[()]"  # where a message is joined from parts (a cause after its context, a reason in brackets)
)
_MIN_PIECE = 6  # shorter pieces (": ", " s") say nothing about the message


def _literals(tree: ast.AST) -> Iterator[str]:
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            yield "".join(v.value if isinstance(v, ast.Constant) and isinstance(v.value, str) else GAP
                          for v in node.values)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.value


def _corpus() -> str:
    texts: list[str] = []
    for folder in ("wmr_drive", "drivers"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            texts.extend(_literals(ast.parse(path.read_text(encoding="utf-8"))))
    return GAP.join(texts)


def quoted_messages(page: str) -> list[str]:
    """The message of each table row: the first code span of its first cell."""
    out = []
    for line in page.splitlines():
        if not line.startswith("| `"):
            continue
        m = re.search(r"(`+)(.+?)\1", line.split(" | ")[0])
        if m:
            out.append(m.group(2).strip())
    return out


def pieces(message: str) -> list[str]:
    """The literal parts of a quoted message, cut at its placeholders."""
    parts = (p.strip(' :,;+-{}"') for p in _PLACEHOLDER.split(message) if p)
    return [p for p in parts if len(p) >= _MIN_PIECE]


def missing(page: str, corpus: str) -> list[tuple[str, str]]:
    return [(msg, piece) for msg in quoted_messages(page) for piece in pieces(msg) if piece not in corpus]


def test_every_message_on_the_troubleshooting_page_is_one_the_code_prints() -> None:
    page = PAGE.read_text(encoding="utf-8")
    assert len(quoted_messages(page)) >= 30  # the page's tables are read at all
    assert missing(page, _corpus()) == []


def test_a_reworded_message_is_found() -> None:
    corpus = GAP.join(["stopped: zero velocity sent and both drives disabled", "cannot reset: " + GAP])
    page = ("| `stopped: zero velocity sent and both drives disabled` | ok | - |\n"
            "| `cannot reset: CAUSE` | ok | - |\n"
            "| `stopped: zero velocity sent and the drives disabled` | changed | - |\n")
    assert missing(page, corpus) == [("stopped: zero velocity sent and the drives disabled",
                                      "zero velocity sent and the drives disabled")]


def test_placeholders_and_example_numbers_are_gaps() -> None:
    assert pieces("arming timed out after 3.0 s: WHEEL drive: no heartbeat received") == [
        "arming timed out after", "no heartbeat received"]
    assert pieces("config error: drives.WHEEL.port: cannot open PATH at BAUD baud: ERROR") == [
        "drives.", "cannot open"]
    assert pieces("robot is in FAULT (CAUSE); send reset first") == ["robot is in", "send reset first"]
