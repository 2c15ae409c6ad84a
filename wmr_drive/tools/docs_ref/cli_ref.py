"""The CLI reference (docs: reference/generated/cli.md) from the argparse parser of wmr_drive.cli.main.

Every command and sub-command with its usage and every option with its help text, as `--help`
shows them. `undocumented()` lists the options without help and `flags()` every (command, flag)
pair, which the tests check the docs' shell examples against.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from wmr_drive.cli.main import build_parser
from wmr_drive.tools.docs_ref.markdown import code, table

_INTRO = """\
# Command line reference

Every `wmr-drive` command and option, generated from the command's own argument parser
(`wmr_drive/cli/main.py` and each command's `add_arguments`) when the documentation is built, so
this page says what `wmr-drive COMMAND --help` says. Exit codes: 0 success, 2 config or usage
error (nothing was sent to any motor), 3 drives failed to arm at start-up, 4 run-time error
(the drives were sent zero and IDLE first).
"""


def sub_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The sub-commands of `parser` by name (empty for a leaf command)."""
    out: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            out.update(action.choices)
    return out


def _help_of(parser: argparse.ArgumentParser, name: str) -> str:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                if choice.dest == name and choice.help:
                    return str(choice.help)
    return ""


def commands(parser: argparse.ArgumentParser | None = None,
             prefix: str = "wmr-drive") -> Iterator[tuple[str, str, argparse.ArgumentParser]]:
    """(full command, its help, its parser) for the top level and every command below it, depth first."""
    parser = parser if parser is not None else build_parser()
    if prefix == "wmr-drive":
        yield prefix, parser.description or "", parser
    for name, sub in sub_parsers(parser).items():
        full = f"{prefix} {name}"
        yield full, _help_of(parser, name), sub
        yield from commands(sub, full)


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions
            if not isinstance(a, argparse._SubParsersAction | argparse._HelpAction)]


def flags() -> set[tuple[str, str]]:
    """(command, flag) for every option string of every command (``("wmr-drive run", "--config")``)."""
    return {(cmd, s) for cmd, _, p in commands() for a in _options(p) for s in a.option_strings}


def undocumented() -> list[str]:
    """``command option`` for each option or positional argument without a help text."""
    return [f"{cmd} {'/'.join(a.option_strings) or a.dest}" for cmd, _, p in commands()
            for a in _options(p) if not a.help or a.help == argparse.SUPPRESS]


def _argument(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.metavar is not None:
        return str(action.metavar)
    if action.choices is not None:
        return "{" + ",".join(str(c) for c in action.choices) + "}"
    return action.dest.upper() if action.option_strings else action.dest


def _default(action: argparse.Action) -> str:
    if action.required:
        return "(required)"
    if action.default in (None, argparse.SUPPRESS, False, []) or action.nargs == 0:
        return ""
    return code(action.default)


def render() -> str:
    parts = [_INTRO]
    for full, help_text, parser in commands():
        depth = full.count(" ")
        parts.append(f"\n{'#' * min(depth + 1, 3) if depth else '##'} {code(full)}\n\n")
        if help_text:
            parts.append(help_text[0].upper() + help_text[1:].rstrip(".") + ".\n\n")
        parts.append(f"```text\n{parser.format_usage().strip()}\n```\n\n")
        opts = _options(parser)
        if opts:
            parts.append(table(("option", "argument", "default", "what"), (
                (", ".join(code(s) for s in a.option_strings) or code(a.dest), _argument(a), _default(a), a.help or "")
                for a in opts)))
    return "".join(parts)
