"""The compiled copy of `make fast` behaves bit for bit like the pure sources.

Deselected by default (`-m compiled`, about 4 minutes: the build takes 3): it uses the build in
build/compiled when that is fresh, else compiles into a temporary folder. Checks:
- the hot modules really load from their C extensions (not the copied .py beside them);
- `simulate` writes the golden CSVs byte for byte for every drive family;
- the real-time daemon on the compiled copy arms, drives and, on SIGTERM, ends with exit 0 after
  zero velocity and both drives disabled.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.test_golden_csv import CASES, GOLDEN
from wmr_drive.tools import compiled_build

pytestmark = [pytest.mark.compiled, pytest.mark.timeout(900)]
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    fresh = REPO / "build" / "compiled"
    if compiled_build.stale_source(fresh) is None:
        return fresh
    out = tmp_path_factory.mktemp("compiled")
    compiled_build.build(out)
    return out


def _python(tree: Path, *argv: str, **kwargs: object) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run([sys.executable, "-P", *argv], env=env, cwd=REPO, capture_output=True,
                          text=True, check=True, timeout=120, **kwargs)  # type: ignore[call-overload]


def test_the_hot_modules_load_from_their_extensions(tree: Path) -> None:
    hot = ["wmr_drive.core.state_machine", "wmr_drive.runtime.control", "drivers.can_port",
           "drivers.odrive.axis", "sim_bus.robot", "sim_bus.virtual_fast"]
    done = _python(tree, "-c", "import importlib, sys\n"
                   "for name in sys.argv[1:]: print(importlib.import_module(name).__file__)", *hot)
    files = done.stdout.split()
    assert len(files) == len(hot)
    for name, file in zip(hot, files, strict=True):
        assert file.startswith(str(tree)) and file.endswith(".so"), (name, file)


@pytest.mark.parametrize(("config", "trajectory", "golden"), CASES, ids=[c[2] for c in CASES])
def test_simulate_on_the_compiled_copy_writes_the_golden_csv(tree: Path, tmp_path: Path, config: str,
                                                              trajectory: str, golden: str) -> None:
    out = tmp_path / golden
    _python(tree, "-m", "wmr_drive.cli", "simulate", "--config", str(REPO / "config" / f"{config}.yaml"),
            "--trajectory", trajectory, "--duration", "3", "--log", str(out))
    assert out.read_bytes() == (GOLDEN / golden).read_bytes()


def test_the_compiled_daemon_stops_with_zero_and_idle_on_sigterm(tree: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-P", "-m", "wmr_drive.cli", "run", "--config", str(REPO / "config" / "sim.yaml"),
         "--trajectory", '{"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}'],
        env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        time.sleep(4.0)
        assert proc.poll() is None, proc.communicate()[0]
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, output
    assert "TRACKING" in output, output
    assert "stopped: zero velocity sent and both drives disabled" in output, output


def test_bench_measures_the_compiled_copy(tree: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "wmr_drive.cli", "bench", "--compiled", str(tree), "--seconds", "2",
                           "--json"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(done.stdout)
    assert results["build"] == "compiled"
    # Figures only (timing belongs in the bench's report, not in assertions): each one is there.
    simulate = results["simulate"]
    assert math.isfinite(simulate["speed_up_over_pure"]) and simulate["pure_process_real_time_factor"] > 0
    loop = results["loop"]
    for key in ("python_can_p50_us", "python_can_recv_p50_us", "without_python_can_p50_us", "cycle_p50_us"):
        assert math.isfinite(loop[key]) and loop[key] > 0, (key, loop)
    assert math.isnan(loop["update_p50_us"])  # the split needs wrappable methods: not measured

