"""`wmr-drive simulate --log` writes the same CSV bytes as the committed golden files.

The golden files were written by the release before the package tree was re-layered (issue 13);
any change to the control law, the drivers, the simulator or the CSV writer that moves a single
digit fails here. A deliberate change regenerates them with the command in `_simulate` and says
why in its commit.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "golden"
DIAGONAL = '{"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}'
CIRCLE = '{"kind": "circle", "radius": 1.0, "speed": 0.3}'

CASES = [
    ("sim", DIAGONAL, "simulate-sim-diagonal-3s.csv"),
    ("sim", CIRCLE, "simulate-sim-circle-3s.csv"),
    ("sim-cia402", DIAGONAL, "simulate-sim-cia402-diagonal-3s.csv"),
    ("sim-roboclaw", DIAGONAL, "simulate-sim-roboclaw-diagonal-3s.csv"),
]


def _simulate(config: str, trajectory: str, out: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "wmr_drive.cli", "simulate", "--config", str(REPO / "config" / f"{config}.yaml"),
         "--trajectory", trajectory, "--duration", "3", "--log", str(out)],
        check=True, capture_output=True, timeout=60,
    )


@pytest.mark.parametrize(("config", "trajectory", "golden"), CASES, ids=[c[2] for c in CASES])
def test_simulate_csv_is_byte_identical_to_the_golden_file(config: str, trajectory: str, golden: str,
                                                            tmp_path: Path) -> None:
    out = tmp_path / golden
    _simulate(config, trajectory, out)
    expected = (GOLDEN / golden).read_bytes()
    got = out.read_bytes()
    if got != expected:
        exp_lines, got_lines = expected.splitlines(), got.splitlines()
        first = next((i for i, (a, b) in enumerate(zip(exp_lines, got_lines, strict=False)) if a != b),
                     min(len(exp_lines), len(got_lines)))
        pytest.fail(f"{golden}: first difference at line {first + 1}:\n"
                    f"  golden: {exp_lines[first] if first < len(exp_lines) else b'<end>'!r}\n"
                    f"  now:    {got_lines[first] if first < len(got_lines) else b'<end>'!r}")
    assert len(got.splitlines()) == 302  # header + 301 cycles (t = 0 .. 3 s at 100 Hz)
