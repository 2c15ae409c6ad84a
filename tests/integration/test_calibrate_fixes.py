"""`wmr-drive calibrate fixes`: the guided straight + figure-8 run on the daemon's estimator (lock-step)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from wmr_drive.cli.main import main
from wmr_drive.config import load
from wmr_drive.runtime.calibration_store import load_calibration
from wmr_drive.tools.calibrate import command as calibrate
from wmr_drive.tools.calibrate.guided import run_fixes

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "sim.yaml")
TRUTH = ["--set", "sim.right_wheel_radius_m=0.09", "--set", "sim.track_half_width_m=0.3296",
         "--set", "sim.slip_noise_m=2.5e-5",
         "--set", "sim.pose_fixes={rate_hz: 5, sigma_xy_m: 0.01, latency_s: 0.1, jitter_s: 0.02, phase_s: 0.003}"]


def test_the_guided_run_learns_all_three_and_writes_the_state_file(capsys: pytest.CaptureFixture[str],
                                                                     tmp_path: Path) -> None:
    state = tmp_path / "calibration.json"
    code = main(["calibrate", "--config", CONFIG, *TRUTH, "fixes", "--state-file", str(state), "--yes", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["accepted"] and out["reasons"] == []
    # The truth is 18 % and 3 % off the nominal the robot starts from; one figure-8 after the leg.
    errors = out["error_fraction"]
    assert abs(errors["right"]) < 0.005 and abs(errors["left"]) < 0.005 and abs(errors["track"]) < 0.01
    est = out["estimate"]
    assert est["right_radius_multiplier_sigma"] < 0.003 and est["track_half_width_sigma_m"] < 0.005 * 0.3296
    assert 0.8 <= est["nis_per_dof_recent"] <= 1.3 and est["clamped"] == 0
    record = load_calibration(state)
    assert record is not None and record.robot_id == "sim1"
    assert record.right_radius_multiplier == pytest.approx(est["right_radius_multiplier"])
    assert record.track_half_width_m == pytest.approx(est["track_half_width_m"])


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    return parser.parse_args(["--config", CONFIG, *argv])


def test_not_accepted_or_declined_writes_nothing(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    state = tmp_path / "calibration.json"
    cfg = load(CONFIG, [t for t in TRUTH if t != "--set"])
    # Declined at the prompt: accepted, but nothing written.
    args = _args("fixes", "--state-file", str(state), "--straight", "1", "--max-loops", "1")
    assert run_fixes(args, cfg, ask=lambda _q: "n") == 0
    assert not state.exists()
    assert "accepted" in capsys.readouterr().out
    # Thresholds no run can meet: not accepted (exit 1), the reasons printed, nothing written.
    args = _args("fixes", "--state-file", str(state), "--straight", "1", "--max-loops", "1",
                 "--max-sigma-pct", "0.01", "--yes")
    assert run_fixes(args, cfg) == 1
    assert not state.exists()
    assert "NOT accepted: sigma C_r" in capsys.readouterr().out


def test_without_simulated_fixes_it_says_what_is_missing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--config", CONFIG, "fixes"]) == 2
    assert "sim.pose_fixes" in capsys.readouterr().err
