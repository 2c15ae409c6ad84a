"""The repository stands alone: no tracked file names a folder outside it or a path of the machine
it was developed on (a user's clone has neither), and the product finds its data inside itself."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Built from pieces so that this file does not match itself.
_SIBLING = re.escape("..") + "/" + "shared"
_DEV_PATHS = "|".join(["/" + "work" + "/", "/" + "root" + r"/\.", "/" + "home" + "/[A-Za-z0-9_.-]+/"])
FORBIDDEN = re.compile(f"{_SIBLING}|{_DEV_PATHS}")


def _tracked_files() -> list[Path]:
    if shutil.which("git") and (ROOT / ".git").exists():
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
        return [ROOT / name for name in out.decode().split("\0") if name]
    skip = {".git", ".venv", "build", ".mypy_cache", ".ruff_cache", ".pytest_cache", "__pycache__"}
    return [p for p in ROOT.rglob("*") if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]


def test_no_tracked_file_names_the_shared_folder_or_a_development_machine_path() -> None:
    files = _tracked_files()
    assert len(files) > 100
    own_root = str(ROOT)
    hits = []
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError):
            continue  # binary (PNG) or deleted in the work tree
        for n, line in enumerate(text.splitlines(), 1):
            if FORBIDDEN.search(line) or own_root in line:
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not hits, "paths outside the repository:\n" + "\n".join(hits)


def test_the_forbidden_patterns_catch_what_they_are_for() -> None:
    for bad in ["see ../" + "shared/docs/x.md", "/" + "work/shared/reference/a.yaml", "/" + "home/alice/robot",
                "/" + "root/.pyenv/shims"]:
        assert FORBIDDEN.search(bad), bad
    for fine in ["docs/drives.md §3", "ProtectHome= hides /root and /home", "DESTDIR=/tmp/stage", "port.shared"]:
        assert not FORBIDDEN.search(fine), fine
