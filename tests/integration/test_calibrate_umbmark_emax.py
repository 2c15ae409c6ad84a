"""`calibrate umbmark`: Borenstein's E_max after says which parameters its squares drove with.

The result printed is the mean of the passes' estimates, which no run has driven; E_max after was
the last pass's (measured with that pass's parameters) and printed as if it were the result's.
Now the output says so, or with --verify one more pass drives the squares with the result.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.cli.main import main

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "sim.yaml")
QUICK = ["--runs", "1", "--straight-runs", "1", "--passes", "2", "--min-passes", "2", "--side", "1.0",
         "--distance", "1.0", "--speed", "0.3", "--no-baseline", "--from-truth"]


def _calibrate(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(["calibrate", "--config", CONFIG, "--set", "sim.right_wheel_radius_m=0.09",
                 "--set", "sim.track_half_width_m=0.3296", "umbmark", *QUICK, *args])
    return code, capsys.readouterr().out


def test_without_verify_e_max_after_names_the_last_pass_s_parameters(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _calibrate(capsys, "--json")
    out: dict[str, Any] = json.loads(text)
    assert code == 0 and out["e_max_after_m"] == out["passes"][-1]["e_max_m"]
    assert out["e_max_after_with_result"] is False
    assert out["e_max_after_parameters"] != out["result"]  # pass 2 drove pass 1's estimate, corrected
    assert out["runs"] == 2 * (1 + 2)
    code, text = _calibrate(capsys)
    assert code == 0
    line = next(x for x in text.splitlines() if "E_max after" in x)
    p = out["e_max_after_parameters"]
    assert f"measured in pass 2's squares with C_r {p['right_radius_multiplier']:.6f}" in line
    assert "not the result below" in line and "--verify" in line
    assert "E_max before: " in text and "(pass 1, after its straight runs)" in text


def test_verify_drives_the_squares_with_the_result_for_e_max_after(capsys: pytest.CaptureFixture[str]) -> None:
    code, text = _calibrate(capsys, "--json", "--verify")
    out: dict[str, Any] = json.loads(text)
    assert code == 0 and out["runs"] == 2 * (1 + 2) + 2  # one CW and one CCW square more
    assert out["e_max_after_with_result"] is True and out["e_max_after_parameters"] == out["result"]
    assert out["e_max_after_m"] != out["passes"][-1]["e_max_m"]
    assert out["e_max_after_m"] < 0.01  # no slip noise: the result's squares close to millimetres
    code, text = _calibrate(capsys, "--verify")
    assert code == 0
    assert "E_max after: " in text and "(verification pass with the result below)" in text
