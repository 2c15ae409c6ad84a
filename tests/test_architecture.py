"""Size limits of the code (docs/architecture.md, "Where each rule is enforced").

No module over 450 lines in wmr_drive/, drivers/ and sim_bus/ (tests/ is not checked); no function
over 60 lines in wmr_drive/core/ and wmr_drive/runtime/, where each function should read as one
step. Import rules between packages are import-linter contracts in pyproject.toml (`lint-imports`,
run by `make test`), not tests here.
"""

from __future__ import annotations

import ast
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 60
MODULE_LIMIT_DIRS = ("wmr_drive", "drivers", "sim_bus")
FUNCTION_LIMIT_DIRS = ("wmr_drive/core", "wmr_drive/runtime")


def _python_files(*dirs: str) -> list[Path]:
    files = sorted(path for d in dirs for path in (ROOT / d).rglob("*.py"))
    # A wrong ROOT or a renamed folder would make every check below pass on nothing.
    assert files, f"no Python files under {dirs} in {ROOT}"
    return files


def _line_count(source: str) -> int:
    return len(source.splitlines())


def long_functions(source: str, limit: int) -> list[tuple[int, str, int]]:
    """(line of the def, qualified name, length in lines) of each function longer than `limit` lines.

    The length runs from the `def` line to the function's last line (decorators not counted, the
    docstring counted). Methods and nested functions are checked too; a nested function's lines
    also count towards the function around it.
    """
    offenders: list[tuple[int, str, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                end = child.end_lineno if child.end_lineno is not None else child.lineno
                length = end - child.lineno + 1
                if length > limit:
                    offenders.append((child.lineno, name, length))
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return offenders


def test_no_module_is_over_450_lines() -> None:
    offenders = []
    for path in _python_files(*MODULE_LIMIT_DIRS):
        lines = _line_count(path.read_text(encoding="utf-8"))
        if lines > MAX_MODULE_LINES:
            offenders.append(f"{path.relative_to(ROOT)}: {lines} lines")
    assert not offenders, f"modules over {MAX_MODULE_LINES} lines (split them by job):\n" + "\n".join(offenders)


def test_no_function_in_core_or_runtime_is_over_60_lines() -> None:
    offenders = []
    for path in _python_files(*FUNCTION_LIMIT_DIRS):
        for line, name, length in long_functions(path.read_text(encoding="utf-8"), MAX_FUNCTION_LINES):
            offenders.append(f"{path.relative_to(ROOT)}:{line} {name}: {length} lines")
    assert not offenders, f"functions over {MAX_FUNCTION_LINES} lines in core/ and runtime/:\n" + "\n".join(offenders)


# --- the checks themselves: a limit that a checker bug made unreachable would pass forever ---


def _function_of(body_lines: int, indent: str = "") -> str:
    body = "".join(f"{indent}    x = {i}\n" for i in range(body_lines))
    return f"{indent}def f() -> None:\n{body}"


def test_a_function_of_exactly_the_limit_passes_and_one_more_line_fails() -> None:
    assert long_functions(_function_of(59), limit=60) == []  # def line + 59 = 60 lines
    assert long_functions(_function_of(60), limit=60) == [(1, "f", 61)]


def test_methods_nested_and_async_functions_are_found_with_their_qualified_names() -> None:
    source = textwrap.dedent(
        """\
        import math


        class Outer:
            @staticmethod
            async def method() -> None:
                def inner() -> None:
                    a = 1
                    b = 2
                    c = 3
                return None
        """
    )
    # method: lines 6-11 (6 lines, decorator on line 5 not counted); inner: lines 7-10 (4 lines).
    assert long_functions(source, limit=3) == [(6, "Outer.method", 6), (7, "Outer.method.inner", 4)]
    assert long_functions(source, limit=5) == [(6, "Outer.method", 6)]
    assert long_functions(source, limit=6) == []


def test_functions_inside_if_and_try_blocks_are_found() -> None:
    in_if = "if True:\n" + _function_of(3, indent="    ")  # lines 1-5, def on line 2
    in_except = "try:\n    pass\nexcept Exception:\n" + _function_of(4, indent="    ")  # def on line 9
    assert long_functions(in_if + in_except, limit=2) == [(2, "f", 4), (9, "f", 5)]


def test_module_length_counts_lines_with_or_without_a_final_newline() -> None:
    assert _line_count("a = 1\nb = 2\n") == 2
    assert _line_count("a = 1\nb = 2") == 2
    assert _line_count("") == 0
