"""Localization through the whole stack in lock-step (`simulate`: daemon loop, ODrive driver, CAN frames,
simulated robot), fixes injected by the test from the simulator's ground truth, judged on ground truth.

The robot starts from the nominal geometry (C_r = 1) while its true right wheel is worn to 0.09 m
(C_r = 0.818); fixes are 5 Hz, 10 mm, captured 100 ms before they are handed to the daemon,
stamped with their capture time (the ingestion path of `ControlCore.submit_fix`).
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wmr_drive.cli.app import CSV_COLUMNS, simulate
from wmr_drive.config import load
from wmr_drive.core.localization import PoseFix
from wmr_drive.runtime.calibration_store import CalibrationRecord, load_calibration, save_calibration

REPO = Path(__file__).resolve().parents[2]
DIAGONAL: dict[str, Any] = {"kind": "line", "start": [0, 0], "end": [10, 10], "speed": 0.1}
WORN_RIGHT = 0.09 / 0.11


class FixInjector:
    """on_cycle: every 0.2 s a fix of the true pose, delivered latency_s later; records truth and estimates."""

    def __init__(self, seed: int, latency_s: float = 0.1, stop_s: float = math.inf) -> None:
        self.rng = random.Random(seed)
        self.latency_s = latency_s
        self.stop_s = stop_s
        self.pending: list[tuple[float, PoseFix]] = []
        self.rows: list[tuple[float, ...]] = []

    def __call__(self, t_s: float, core: Any, robot: Any) -> None:
        tx, ty, _ = robot.truth_pose
        if round(t_s * 100) % 20 == 0 and 0.0 < t_s < self.stop_s:
            fix = PoseFix(tx + self.rng.gauss(0, 0.01), ty + self.rng.gauss(0, 0.01), None, t_s, 0.01, None, "test")
            self.pending.append((t_s + self.latency_s, fix))
        while self.pending and self.pending[0][0] <= t_s + 1e-9:
            core.submit_fix(self.pending.pop(0)[1])
        loc = core.latest_sample().localization
        self.rows.append((t_s, tx, ty, loc.right_radius_multiplier, loc.left_radius_multiplier))

    def array(self) -> np.ndarray:
        return np.array(self.rows)


def _config(*overrides: str) -> Any:
    return load(REPO / "config" / "sim.yaml", ["localization.enabled=true", "sim.right_wheel_radius_m=0.09",
                                              *overrides])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_worn_right_wheel_is_calibrated_and_the_true_robot_tracks_the_diagonal_to_millimetres(seed: int) -> None:
    inject = FixInjector(seed)
    summary = simulate(_config(), DIAGONAL, 60.0, on_cycle=inject)
    a = inject.array()
    t, c_r = a[:, 0], a[:, 3]
    err = np.abs(c_r / WORN_RIGHT - 1.0)
    assert np.all(err[t >= 40.0] < 0.01)  # within 1 % by 40 s, and stays
    assert err[-1] < 0.005
    true_cross = (a[:, 2] - a[:, 1]) / math.sqrt(2.0)  # distance of the true robot from the line y = x
    late = true_cross[t >= 30.0]
    assert float(np.sqrt(np.mean(late ** 2))) <= 0.005
    assert float(np.max(np.abs(late))) <= 0.020
    loc = summary["localization"]
    assert loc["mode"] == "fused" and loc["fixes"]["accepted"] > 280 and loc["clamped"] == 0
    assert abs(loc["left_radius_multiplier"] - 1.0) < 0.005
    assert loc["right_radius_multiplier_sigma"] < 0.005  # converged: the kinematics take it


def test_dead_reckoning_after_the_fixes_stop_uses_the_calibrated_wheels() -> None:
    inject = FixInjector(seed=7, stop_s=60.0)
    summary = simulate(_config(), DIAGONAL, 141.0, on_cycle=inject)
    a = inject.array()
    after = a[a[:, 0] >= 60.0]
    true_cross = (after[:, 2] - after[:, 1]) / math.sqrt(2.0)
    assert float(np.sqrt(np.mean(true_cross ** 2))) <= 0.2  # over the last 8 m (uncalibrated: metres)
    assert summary["localization"]["mode"] == "dead_reckoning"


def test_enabled_without_fixes_writes_todays_csv_with_the_new_columns_appended(tmp_path: Path) -> None:
    log = tmp_path / "run.csv"
    summary = simulate(load(REPO / "config" / "sim.yaml", ["localization.enabled=true"]), DIAGONAL, 3.0,
                       log_path=str(log))
    golden = (REPO / "tests" / "golden" / "simulate-sim-diagonal-3s.csv").read_text().splitlines()
    got = log.read_text().splitlines()
    assert len(got) == len(golden) == 302
    n = len(CSV_COLUMNS)
    assert got[0].split(",")[n:] == ["right_radius_multiplier_est", "left_radius_multiplier_est",
                                     "track_half_width_est_m", "localization_mode", "odom_x_m", "odom_y_m",
                                     "odom_theta_rad"]
    for mine, theirs in zip(got, golden, strict=True):  # every value of today's columns, digit for digit
        assert mine.split(",")[:n] == theirs.split(",")
    assert got[-1].split(",")[n + 3] == "dead_reckoning"
    assert summary["localization"]["fixes"]["accepted"] == 0


def test_state_file_is_written_and_loaded_as_an_inflated_prior(tmp_path: Path) -> None:
    state = tmp_path / "calibration.json"
    first = simulate(_config(), DIAGONAL, 30.0, on_cycle=FixInjector(seed=3), state_file=str(state))
    record = load_calibration(state)
    assert record is not None and record.robot_id == "sim1" and record.accepted_fixes > 100
    assert record.right_radius_multiplier == pytest.approx(first["localization"]["right_radius_multiplier"], abs=1e-6)
    # The next run, without fixes, starts from it: same C_r, sigma x2 but at least 1 % (not the 15 % default).
    second = simulate(_config(), DIAGONAL, 1.0, state_file=str(state))
    loc = second["localization"]
    assert loc["right_radius_multiplier"] == pytest.approx(record.right_radius_multiplier, abs=1e-6)
    assert loc["right_radius_multiplier_sigma"] == pytest.approx(
        max(2.0 * record.right_radius_multiplier_sigma, 0.01), rel=0.02)
    # A run without fixes leaves the file alone; without --state-file nothing is read or written.
    assert json.loads(state.read_text())["saved_unix_s"] == record.saved_unix_s
    third = simulate(_config(), DIAGONAL, 1.0)
    assert third["localization"]["right_radius_multiplier_sigma"] == pytest.approx(0.15, rel=0.01)


@pytest.mark.parametrize(("saved_sigma", "applied"), [(0.002, True), (0.02, False)])
def test_a_saved_calibration_drives_a_robot_without_fixes(tmp_path: Path, saved_sigma: float, applied: bool) -> None:
    # The state file of an earlier calibration (C_r at the truth) and no fix source at all: with
    # sigmas below the apply thresholds the robot starts calibrated and dead-reckons the whole
    # diagonal with them; above them it stays on the configured geometry (metres off, as today).
    state = tmp_path / "calibration.json"
    save_calibration(state, CalibrationRecord(
        robot_id="sim1", wheel_radius_m=0.11, right_radius_multiplier=WORN_RIGHT,
        right_radius_multiplier_sigma=saved_sigma, left_radius_multiplier=1.0, left_radius_multiplier_sigma=saved_sigma,
        track_half_width_m=0.32, track_half_width_sigma_m=0.32 * saved_sigma, distance_m=100.0,
        distance_since_fix_m=0.0, accepted_fixes=500, saved_unix_s=1.0, last_fix_unix_s=1.0))
    out = simulate(_config(), DIAGONAL, 150.0, state_file=str(state))
    off_m = math.hypot(out["true_x_m"] - 10.0, out["true_y_m"] - 10.0)
    loc = out["localization"]
    assert loc["fixes"]["accepted"] == 0 and loc["mode"] == "dead_reckoning"
    if applied:
        assert loc["applied"] == pytest.approx([WORN_RIGHT, 1.0, 0.32], abs=1e-6)
        assert off_m < 0.05, off_m  # raw odometry on the configured geometry: 17.7 m
    else:
        assert loc["applied"] == [1.0, 1.0, 0.32]
        assert off_m > 5.0, off_m
