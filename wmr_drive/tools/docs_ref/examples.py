"""What the docs' examples name, checked against the code: shell commands against the CLI's parser,
example configs against the schema (the tests in tests/unit/test_docs_reference.py run these).

Pure text functions: the tests read the pages and pass their text in.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator

from wmr_drive.tools.docs_ref.cli_ref import sub_parsers

_FENCE = re.compile(r"^(`{3,}|~{3,})\s*(\S*)")
_INLINE = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
_INCLUDE = re.compile(r"^(`{3,})\{literalinclude\}\s+(\S+)")
_PLACEHOLDER = re.compile(r"^[A-Z][A-Z_.]*$|^\.\.\.$|^<.*>$")


def fenced_blocks(text: str) -> Iterator[tuple[str, str]]:
    """(info string, body) of every fenced code block of a Markdown page."""
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        fence, info = m.group(1), m.group(2)
        body: list[str] = []
        i += 1
        while i < len(lines) and not lines[i].startswith(fence):
            body.append(lines[i])
            i += 1
        yield info, "\n".join(body)
        i += 1


def included_files(text: str) -> list[str]:
    """The paths of the page's ```{literalinclude} PATH blocks (relative to the page)."""
    return [m.group(2) for line in text.splitlines() if (m := _INCLUDE.match(line))]


def shell_commands(text: str) -> list[str]:
    """Every `wmr-drive ...` command line of a page: in code blocks (continuation lines joined, a
    leading `$ ` dropped) and in inline code spans."""
    out: list[str] = []
    for info, body in fenced_blocks(text):
        if info.startswith("{") or info in {"yaml", "json", "json5", "python", "ini", "toml"}:
            continue
        joined = re.sub(r"\\\n\s*", " ", body)
        for line in joined.splitlines():
            line = line.strip().removeprefix("$ ").strip()
            if line.startswith("wmr-drive "):
                out.append(line)
    prose = re.sub(r"^(`{3,}|~{3,}).*?^\1", "", text, flags=re.S | re.M)
    out.extend(m.group(1).strip() for m in _INLINE.finditer(prose) if m.group(1).startswith("wmr-drive "))
    return out


def _tokens(line: str) -> list[str]:
    line = re.sub(r"'[^']*'|\"[^\"]*\"", "VALUE", line)  # quoted values (JSON, YAML) are one value
    out = []
    for raw in re.split(r"[\s|]+", line):
        token = raw.strip("[](){},;").removesuffix("...")
        if token:
            out.append(token)
    return out


def _takes_value(parser: argparse.ArgumentParser, flag: str) -> bool:
    for action in parser._actions:
        if flag in action.option_strings:
            return action.nargs != 0
    return False


def _positionals(parser: argparse.ArgumentParser) -> int:
    """How many positional words the command takes before its sub-command (send's ROBOT)."""
    return sum(1 for a in parser._actions if not a.option_strings
               and not isinstance(a, argparse._SubParsersAction) and a.nargs in (None, 1))


def check_command(line: str, parser: argparse.ArgumentParser) -> list[str]:
    """What `line` names that the parser does not have: an unknown command or an option of none.

    Walks the line as argparse would: the command's positional words first, then a word that is a
    sub-command of the current command descends into it; `--flag` (or `--flag=value`) must be an
    option of the current command. A placeholder (COMMAND, ...) ends the check.
    """
    problems: list[str] = []
    tokens = _tokens(line)
    if not tokens or tokens[0] != "wmr-drive":
        return problems
    command, current = "wmr-drive", parser
    words_left, skip_value = _positionals(current), False
    for token in tokens[1:]:
        if token.startswith("--") and len(token) > 2:
            flag = token.split("=", 1)[0]
            if flag not in {s for a in current._actions for s in a.option_strings}:
                problems.append(f"{line!r}: `{command}` has no option {flag}")
            skip_value = "=" not in token and _takes_value(current, flag)
            continue
        if skip_value or token.startswith("-"):
            skip_value = False
            continue
        subs = sub_parsers(current)
        if token in subs:
            command, current = f"{command} {token}", subs[token]
            words_left = _positionals(current)
        elif words_left > 0:
            words_left -= 1
        elif subs:
            if _PLACEHOLDER.match(token) or not token[0].isalpha():
                break
            problems.append(f"{line!r}: `{command}` has no command {token!r}")
            break
    return problems
