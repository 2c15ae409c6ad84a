"""requirements.lock: the environment under test is the locked one, and the lock matches pyproject."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from wmr_drive.tools import lockfile as lf

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / lf.LOCK_NAME


def _lock() -> dict[str, list[lf.LockEntry]]:
    return lf.sections(LOCK.read_text(encoding="utf-8"))


def _names(requirements: list[str]) -> set[str]:
    return {lf.normalise(re.split(r"[\s<>=!~;\[]", r, maxsplit=1)[0]) for r in requirements}


def test_the_installed_distributions_are_the_locked_versions() -> None:
    entries = [e for section in _lock().values() for e in section]
    diff = lf.differences(entries, lf.installed_versions())
    assert not diff, "installed versions differ from requirements.lock (run `make venv`):\n" + "\n".join(diff)


def test_every_dependency_of_pyproject_is_locked_in_its_section() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    lock = {name: {e.name for e in entries} for name, entries in _lock().items()}
    assert _names(project["project"]["dependencies"]) <= lock["runtime"]
    assert _names(project["build-system"]["requires"]) <= lock["runtime"] | lock["build"]
    assert _names(project["project"]["optional-dependencies"]["test"]) <= lock["runtime"] | lock["test"]


def test_every_entry_is_pinned_with_hashes_and_no_package_is_locked_twice_for_one_environment() -> None:
    seen: set[tuple[str, str | None]] = set()
    for entries in _lock().values():
        for e in entries:
            assert "--hash=sha256:" in e.text, e.name
            assert (e.name, e.marker) not in seen, e.name
            seen.add((e.name, e.marker))
    assert len(seen) > 40  # the whole transitive closure, not only the direct dependencies


def test_the_lock_is_in_the_layout_make_lock_writes() -> None:
    text = LOCK.read_text(encoding="utf-8")
    assert lf.render(lf.sections(text)) == text
    # `make install` keeps what comes before the test section: runtime, then build
    assert text.index("section: runtime") < text.index("section: build") < text.index("section: test")


def test_differences_name_each_package_missing_or_at_another_version() -> None:
    entries = lf.parse_entries(
        "a==1.0 \\\n    --hash=sha256:00\nb-c==2.0 \\\n    --hash=sha256:11\n"
        "d==3.0 ; python_full_version < '3.0' \\\n    --hash=sha256:22\n"
    )
    assert [(e.name, e.version, e.marker) for e in entries] == [
        ("a", "1.0", None), ("b-c", "2.0", None), ("d", "3.0", "python_full_version < '3.0'")]
    diff = lf.differences(entries, {"a": "1.1"})
    assert diff == ["a: locked 1.0, installed 1.1", "b-c: locked 2.0, not installed"]  # d: not this Python
    assert lf.differences(entries, {"a": "1.0", "b-c": "2.0"}) == []


def test_split_sections_refuses_a_pin_the_full_resolution_does_not_hold() -> None:
    full = lf.parse_entries("a==1.0 \\\n    --hash=sha256:00\nb==2.0 \\\n    --hash=sha256:11\n")
    runtime = lf.parse_entries("a==1.0 \\\n    --hash=sha256:00\n")
    out = lf.split_sections(full, runtime, [])
    assert [e.name for e in out["runtime"]] == ["a"] and [e.name for e in out["test"]] == ["b"]
    with pytest.raises(ValueError, match=r"a==0\.9"):
        lf.split_sections(full, lf.parse_entries("a==0.9 \\\n    --hash=sha256:00\n"), [])


def test_check_exits_non_zero_and_names_the_package(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lock = tmp_path / "requirements.lock"
    lock.write_text(lf.render({"test": lf.parse_entries("pytest==0.0.1 \\\n    --hash=sha256:00\n")}),
                    encoding="utf-8")
    assert lf.main(["check", "--lock", str(lock)]) == 1
    assert "pytest: locked 0.0.1, installed" in capsys.readouterr().err
