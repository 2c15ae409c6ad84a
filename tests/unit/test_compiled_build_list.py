"""What `make fast` compiles, and its staleness check (the build itself: -m compiled)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from wmr_drive.tools import compiled_build

REPO = Path(__file__).resolve().parents[2]


def test_every_module_left_as_python_still_exists() -> None:
    # A renamed module would silently move into the compiled set without its reason being read.
    for path in compiled_build.NOT_COMPILED:
        assert (REPO / path).exists(), path


def test_the_cycle_is_compiled_and_the_exclusions_are_not() -> None:
    modules = set(compiled_build.compiled_modules())
    for hot in ("wmr_drive/core/state_machine.py", "wmr_drive/core/safety.py", "wmr_drive/runtime/control.py",
                "drivers/can_port.py", "drivers/odrive/axis.py", "sim_bus/robot.py", "sim_bus/virtual_fast.py"):
        assert hot in modules, hot
    assert not any(m.endswith("__init__.py") for m in modules)
    assert "drivers/base.py" not in modules
    assert "drivers/roboclaw/port.py" in modules
    assert not any(m.startswith("sim_bus/cia402/") for m in modules)
    assert not any(m.startswith(("wmr_drive/cli/", "wmr_drive/tools/", "wmr_drive/telemetry/")) for m in modules)


def test_a_build_older_than_a_source_is_stale(tmp_path: Path) -> None:
    assert compiled_build.stale_source(tmp_path) == tmp_path / ".built"  # nothing built there
    stamp = tmp_path / ".built"
    stamp.touch()
    os.utime(stamp, (0, 0))  # built in 1970: every source is newer
    stale = compiled_build.stale_source(tmp_path)
    assert stale is not None and stale.suffix == ".py"
    future_s = 4_102_444_800  # 2100-01-01
    os.utime(stamp, (future_s, future_s))
    assert compiled_build.stale_source(tmp_path) is None


def test_the_launcher_refuses_a_build_older_than_a_source(tmp_path: Path) -> None:
    launcher = compiled_build.write_launcher(tmp_path, sys.executable)
    stamp = tmp_path / ".built"
    stamp.touch()
    os.utime(stamp, (0, 0))
    done = subprocess.run([str(launcher), "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "run 'make fast' again" in done.stderr, done.stderr
    future_s = 4_102_444_800
    os.utime(stamp, (future_s, future_s))  # fresh: it runs the command (on the sources here)
    done = subprocess.run([str(launcher), "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "simulate" in done.stdout, done.stderr
