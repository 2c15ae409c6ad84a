"""`wmr-drive identify` on synthetic run logs: output, windows, twin, report and exit codes."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.unit.synthetic_wheel import T_S, steps, t_axis, wheel
from wmr_drive.cli.main import main
from wmr_drive.tools.run_metrics import FLOAT_COLUMNS

ROOT = Path(__file__).resolve().parents[2]


def _write_log(path: Path, right_cmd: np.ndarray, left_cmd: np.ndarray, right: np.ndarray,
               left: np.ndarray, t_s: np.ndarray | None = None) -> Path:
    n = len(right_cmd)
    columns = {c: np.zeros(n) for c in FLOAT_COLUMNS}
    columns.update(t_s=t_axis(n) if t_s is None else t_s, right_cmd_rad_s=right_cmd, left_cmd_rad_s=left_cmd,
                   right_rad_s=right, left_rad_s=left)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([*FLOAT_COLUMNS, "state"])
        for i in range(n):
            w.writerow([*(f"{columns[c][i]:.6f}" for c in FLOAT_COLUMNS), "TRACKING"])
    return path


def _two_wheels(tmp_path: Path) -> Path:
    u = steps([0.0, 4.0, 8.0, 0.0, -6.0, 0.0])
    right = wheel(u, tau_s=0.08, delay_s=0.03)
    left = wheel(-u, tau_s=0.05, delay_s=0.01, gain=0.9)
    return _write_log(tmp_path / "run.csv", u, -u, right, left)


def test_json_gives_each_wheel_its_own_dynamics_and_windows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _two_wheels(tmp_path)
    assert main(["identify", str(log), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    right, left = out["dynamics"]["right"], out["dynamics"]["left"]
    assert out["loop_latency_s"] == pytest.approx(T_S)  # no config: one period
    assert right["delay_s"] == pytest.approx(0.03, abs=0.002)
    assert right["time_constant_s"] == pytest.approx(0.08, rel=0.02)
    assert left["delay_s"] == pytest.approx(0.01, abs=0.002)
    assert left["time_constant_s"] == pytest.approx(0.05, rel=0.02)
    assert left["gain"] == pytest.approx(0.9, rel=0.01)
    assert right["fit_rms_rad_s"] < 0.01
    # Steps at 1, 2, 3, 4 and 5 s: windows from 0.3 s before each change to 1 s after, merged.
    assert right["windows_s"] == [[pytest.approx(0.5), pytest.approx(5.99)]]


def test_a_log_at_half_the_loop_rate_still_counts_one_control_period(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A `record` CSV at 50 Hz of the 100 Hz loop: the loop latency is one loop period, not one row.
    u = steps([0.0, 4.0, 8.0, 0.0, -6.0, 0.0])
    right, left = wheel(u, tau_s=0.08, delay_s=0.03), wheel(-u, tau_s=0.05, delay_s=0.01)
    log = _write_log(tmp_path / "run.csv", u[::2], -u[::2], right[::2], left[::2], t_s=t_axis(len(u))[::2])
    assert main(["identify", str(log), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["loop_latency_s"] == pytest.approx(T_S)
    assert out["dynamics"]["right"]["delay_s"] == pytest.approx(0.03, abs=0.002)
    assert out["dynamics"]["right"]["total_delay_s"] == pytest.approx(0.04, abs=0.002)
    assert out["dynamics"]["right"]["time_constant_s"] == pytest.approx(0.08, rel=0.02)
    assert out["dynamics"]["left"]["delay_s"] == pytest.approx(0.01, abs=0.002)


def test_text_names_dead_time_total_fit_error_and_windows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _two_wheels(tmp_path)
    assert main(["identify", str(log), "--config", str(ROOT / "config" / "sim-cia402.yaml")]) == 0
    text = capsys.readouterr().out
    assert "loop latency 20.0 ms (cia402" in text  # CiA 402: one period more than the others
    assert "right: dead time 20.0 ms (total 40.0 ms), time constant 80.0 ms, gain 1.000" in text
    assert "gain 0.900: the wheel does not reach its command" in text
    assert "windows: 0.50-5.99 s" in text


def test_twin_writes_a_valid_config_with_the_identified_dynamics(tmp_path: Path) -> None:
    log = _two_wheels(tmp_path)
    twin = tmp_path / "twin.yaml"
    assert main(["identify", str(log), "--config", str(ROOT / "config" / "sim.yaml"), "--twin", str(twin)]) == 0
    sim = yaml.safe_load(twin.read_text(encoding="utf-8"))["sim"]
    assert sim["right_motor_time_constant_s"] == pytest.approx(0.08, abs=0.002)
    assert sim["right_motor_delay_s"] == pytest.approx(0.03, abs=0.002)
    assert sim["left_motor_time_constant_s"] == pytest.approx(0.05, abs=0.002)
    assert sim["encoder_counts_per_rev"] == 4096  # the rest of the sim section is kept


def test_report_writes_a_summary_and_one_png_per_wheel(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    log = _two_wheels(tmp_path)
    assert main(["identify", str(log), "--report", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "right.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "rep" / "left.png").stat().st_size > 10_000
    assert "right: dead time 30.0 ms" in (tmp_path / "rep" / "identify.md").read_text(encoding="utf-8")


def test_a_wheel_without_steps_exits_1_and_says_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    u = steps([0.0, 5.0, 0.0])
    flat = np.full(len(u), 2.0)
    log = _write_log(tmp_path / "run.csv", u, flat, wheel(u, tau_s=0.08, delay_s=0.0), flat)
    assert main(["identify", str(log)]) == 1
    text = capsys.readouterr().out
    assert "right: dead time 0.0 ms" in text
    assert "left: no fit: the command never changes by 0.40 rad/s within 0.2 s" in text


def test_bad_arguments_and_unreadable_logs_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _two_wheels(tmp_path)
    assert main(["identify", str(log), "--twin", str(tmp_path / "t.yaml")]) == 2
    assert "--twin needs --config" in capsys.readouterr().err
    assert main(["identify", str(tmp_path / "missing.csv")]) == 2
    (tmp_path / "other.csv").write_text("a,b\n1,2\n", encoding="utf-8")
    assert main(["identify", str(tmp_path / "other.csv")]) == 2
    assert "missing column" in capsys.readouterr().err
