"""`wmr-drive simulate` from the command line: CSV columns, CAN logs in python-can's formats, exit codes."""

from __future__ import annotations

import csv
import itertools
import json
import subprocess
import sys
from pathlib import Path

import can
import pytest

REPO = Path(__file__).resolve().parents[2]
COLUMNS = ("t_s, x_m, y_m, theta_rad, x_ref_m, y_ref_m, theta_ref_rad, along_track_m, cross_track_m, "
           "distance_m, heading_err_rad, right_cmd_rad_s, left_cmd_rad_s, right_rad_s, left_rad_s, "
           "true_x_m, true_y_m, true_theta_rad, state, v_ref_m_s, omega_ref_rad_s").split(", ")
LINE = json.dumps({"kind": "line", "start": [0, 0], "end": [1, 0], "speed": 0.2})


def simulate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "wmr_drive.cli", "simulate", "--config", str(REPO / "config" / "sim.yaml"), *args],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )


@pytest.mark.parametrize("suffix", [".asc", ".csv", ".log", ".blf"])
def test_simulate_writes_the_run_csv_and_a_can_log_with_both_directions(tmp_path: Path, suffix: str) -> None:
    run_csv = tmp_path / "run.csv"
    can_log = tmp_path / f"frames{suffix}"
    result = simulate("--trajectory", LINE, "--duration", "2", "--log", str(run_csv), "--can-log", str(can_log),
                      "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["cycles"] == 201  # t = 0, 0.01, ..., 2.00
    with run_csv.open() as fh:
        reader = csv.reader(fh)
        assert next(reader) == COLUMNS
        rows = list(reader)
    assert len(rows) == 201
    assert rows[-1][COLUMNS.index("state")] == "TRACKING"
    v_ref = [float(r[COLUMNS.index("v_ref_m_s")]) for r in rows]
    assert max(v_ref) == pytest.approx(0.2)  # the line's speed, reached by a ramp from rest:
    assert max(abs(b - a) for a, b in itertools.pairwise(v_ref)) <= 0.5 * 0.01 + 1e-12
    frames = list(can.LogReader(str(can_log)))
    ids = {m.arbitration_id for m in frames}
    # Sent by the daemon: Set_Input_Vel of nodes 0 and 1; received: their encoder estimates.
    assert {0x00D, 0x02D, 0x009, 0x029} <= ids
    if suffix in (".asc", ".blf"):  # formats that record the direction
        assert {m.is_rx for m in frames} == {True, False}


def test_simulate_rejects_a_bad_trajectory_with_exit_2_naming_the_field() -> None:
    result = simulate("--trajectory", json.dumps({"kind": "line", "end": [1, 0], "speed": -1}), "--duration", "1")
    assert result.returncode == 2
    assert "speed" in result.stderr


def test_set_overrides_reach_the_simulated_robot() -> None:
    hold = json.dumps({"kind": "hold", "pose": [2.0, 3.0, 0.5]})
    result = simulate("--trajectory", hold, "--duration", "1", "--json", "--set", "sim.start_pose=[2.0, 3.0, 0.5]")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    # Truth and odometry both start (and stay) at the overridden pose.
    assert (summary["true_x_m"], summary["true_y_m"], summary["true_theta_rad"]) == pytest.approx((2.0, 3.0, 0.5))
    assert (summary["x_m"], summary["y_m"], summary["theta_rad"]) == pytest.approx((2.0, 3.0, 0.5))
