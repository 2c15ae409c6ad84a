"""`requirements.lock`: what `make venv` and `make install` install, and the check that they did.

The lock is pip's requirements format with exact versions and hashes, in three sections, in this
order: `runtime` (the package's own dependencies: `make install` on a robot), `build` (the build
backend of pyproject's [build-system]: the project is installed without build isolation, so its
backend is locked too) and `test` (the rest of the `test` extra: `make venv`). `make lock` writes it
with uv (`python -m wmr_drive.tools.lockfile write`), resolving for every Python >= 3.11 and every
platform at once (`--universal`); entries that differ by Python version carry environment markers.

`python -m wmr_drive.tools.lockfile check` (and tests/unit/test_lockfile.py) compares the installed
distributions with the lock and names each one whose version differs. Standard library only: `make
install` runs it with the robot's bare system Python.
"""

from __future__ import annotations

import argparse
import importlib
import re
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

LOCK_NAME = "requirements.lock"
# Where the lock must install from wheels alone (no compiler on a robot): `make lock` fails otherwise.
WHEEL_TARGETS = tuple((python, f"{arch}-unknown-linux-gnu") for python in ("3.11", "3.12", "3.13")
                      for arch in ("x86_64", "aarch64"))
SECTIONS = ("runtime", "build", "test")
_MARK = "# --- section: "
_ENTRY = re.compile(  # name==version [; marker] [\]
    r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)==(?P<version>[^\s;\\]+)\s*(?:;\s*(?P<marker>[^\\]+?))?\s*\\?$")
HEADER = """\
# requirements.lock: every runtime, build and test dependency of wmr-drive, transitive ones
# included, at exact versions with hashes (pip's requirements format; pip install --require-hashes).
# Written by `make lock` (wmr_drive/tools/lockfile.py, with uv) from pyproject.toml: do not edit.
# Run `make lock` after changing a dependency in pyproject.toml, or to take new releases on purpose
# (then `make test` before committing the new lock). Resolved for CPython >= 3.11 on every platform;
# `make lock` checks that CPython 3.11-3.13 on Linux x86_64 and aarch64 install it from wheels alone.
# Sections, in order: runtime (`make install`), build (pyproject's [build-system]), test (`make venv`).
"""


@dataclass(frozen=True)
class LockEntry:
    """One pinned distribution: its block of lines as uv wrote them (hashes and `# via` included)."""

    name: str  # normalised (PEP 503)
    version: str
    marker: str | None
    text: str


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def parse_entries(text: str) -> list[LockEntry]:
    """The entries of a requirements file with hashes; comment lines between entries are dropped."""
    entries: list[LockEntry] = []
    block: list[str] = []

    def flush() -> None:
        if block:
            m = _ENTRY.match(block[0])
            if m is None:
                raise ValueError(f"not a pinned requirement: {block[0]!r}")
            marker = m.group("marker")
            entries.append(LockEntry(normalise(m.group("name")), m.group("version"),
                                     marker.strip() if marker else None, "\n".join(block) + "\n"))
            block.clear()

    for line in text.splitlines():
        if line.startswith((" ", "\t")) and block:
            block.append(line)
        elif not line.strip() or line.startswith("#"):
            flush()
        else:
            flush()
            block.append(line)
    flush()
    return entries


def sections(text: str) -> dict[str, list[LockEntry]]:
    """The lock's entries by section name (a lock without section marks is all `test`)."""
    out: dict[str, list[LockEntry]] = {name: [] for name in SECTIONS}
    current = "test"
    chunk: list[str] = []
    for line in [*text.splitlines(), f"{_MARK}end"]:
        if line.startswith(_MARK):
            out.setdefault(current, []).extend(parse_entries("\n".join(chunk)))
            current, chunk = line[len(_MARK):].split()[0], []
        else:
            chunk.append(line)
    out.pop("end", None)
    return out


def render(by_section: Mapping[str, Iterable[LockEntry]]) -> str:
    parts = [HEADER]
    for name in SECTIONS:
        parts.append(f"\n{_MARK}{name}\n")
        parts.extend(e.text for e in sorted(by_section.get(name, ()), key=lambda e: (e.name, e.marker or "")))
    return "".join(parts)


def split_sections(full: list[LockEntry], runtime: list[LockEntry],
                   build: list[LockEntry]) -> dict[str, list[LockEntry]]:
    """Sections from three resolutions: `full` (everything), and `runtime` and `build` resolved with
    `full` as constraints, so every pin they hold is the same pin as in `full`."""
    pins = {(e.name, e.marker): e.version for e in full}
    for e in [*runtime, *build]:
        if pins.get((e.name, e.marker)) != e.version:
            raise ValueError(f"{e.name}=={e.version} ({e.marker or 'all'}) is not the full resolution's pin")
    seen = {(e.name, e.marker) for e in runtime}
    build_only = [e for e in build if (e.name, e.marker) not in seen]
    seen |= {(e.name, e.marker) for e in build_only}
    by_key = {(e.name, e.marker): e for e in full}  # full's text: its `# via` names every dependant
    return {
        "runtime": [by_key[(e.name, e.marker)] for e in runtime],
        "build": [by_key[(e.name, e.marker)] for e in build_only],
        "test": [e for e in full if (e.name, e.marker) not in seen],
    }


def marker_applies(marker: str | None) -> bool:
    """Whether an entry's environment marker (e.g. python_full_version < '3.12') holds here."""
    if marker is None:
        return True
    try:
        markers = importlib.import_module("packaging.markers")
    except ImportError:  # a robot's runtime venv: pip's own copy of packaging is always there
        markers = importlib.import_module("pip._vendor.packaging.markers")
    return bool(markers.Marker(marker).evaluate())


def differences(entries: Iterable[LockEntry], installed: Mapping[str, str],
                applies: Callable[[str | None], bool] = marker_applies) -> list[str]:
    """One line per locked distribution for this environment that is missing or at another version."""
    out = []
    for e in entries:
        if not applies(e.marker):
            continue
        have = installed.get(e.name)
        if have is None:
            out.append(f"{e.name}: locked {e.version}, not installed")
        elif have != e.version:
            out.append(f"{e.name}: locked {e.version}, installed {have}")
    return out


def installed_versions() -> dict[str, str]:
    return {normalise(d.metadata["Name"]): d.version for d in metadata.distributions() if d.metadata["Name"]}


def _uv(pyproject: Path, out: Path, *extra: str, universal: bool = True) -> list[LockEntry]:
    cmd = [sys.executable, "-m", "uv", "pip", "compile", "--quiet", "--generate-hashes", "--no-header",
           "-o", str(out), *(["--universal", "--python-version", "3.11"] if universal else []), *extra]
    subprocess.run(cmd, check=True, cwd=pyproject.parent)
    # uv names the temporary file of the build requirements in `# via`: name where they come from
    text = re.sub(r"-r \S+/build\.in", "pyproject.toml [build-system]", out.read_text(encoding="utf-8"))
    return parse_entries(text)


def write_lock(root: Path) -> Path:
    """Resolve and write root/requirements.lock (needs uv and the package index)."""
    pyproject = root / "pyproject.toml"
    build_requires = tomllib.loads(pyproject.read_text(encoding="utf-8"))["build-system"]["requires"]
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        (t / "build.in").write_text("\n".join(build_requires) + "\n", encoding="utf-8")
        full = _uv(pyproject, t / "full.txt", "pyproject.toml", str(t / "build.in"), "--extra", "test")
        (t / "pins.txt").write_text("".join(f"{e.name}=={e.version} ; {e.marker}\n" if e.marker
                                            else f"{e.name}=={e.version}\n" for e in full), encoding="utf-8")
        runtime = _uv(pyproject, t / "runtime.txt", "pyproject.toml", "-c", str(t / "pins.txt"))
        build = _uv(pyproject, t / "build.txt", str(t / "build.in"), "-c", str(t / "pins.txt"))
        for python, platform in WHEEL_TARGETS:  # each target installs from wheels within these pins
            _uv(pyproject, t / "target.txt", "pyproject.toml", str(t / "build.in"), "--extra", "test",
                "--python-version", python, "--python-platform", platform, "--only-binary", ":all:",
                "-c", str(t / "pins.txt"), universal=False)
    lock = root / LOCK_NAME
    lock.write_text(render(split_sections(full, runtime, build)), encoding="utf-8")
    return lock


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wmr_drive.tools.lockfile", description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("write", "check"))
    parser.add_argument("--lock", default=LOCK_NAME, help="the lock file (default ./requirements.lock)")
    parser.add_argument("--section", action="append", choices=SECTIONS,
                        help="check only these sections (repeatable; default all)")
    args = parser.parse_args(argv)
    lock = Path(args.lock)
    if args.action == "write":
        print(f"wrote {write_lock(lock.resolve().parent)}")
        return 0
    by_section = sections(lock.read_text(encoding="utf-8"))
    chosen = [e for name in (args.section or SECTIONS) for e in by_section.get(name, [])]
    diff = differences(chosen, installed_versions())
    for line in diff:
        print(f"{lock}: {line}", file=sys.stderr)
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
