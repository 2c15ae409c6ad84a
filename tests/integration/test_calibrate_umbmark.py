"""`wmr-drive calibrate umbmark` against the simulated robot: from truth, from a file, at the prompt."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from wmr_drive.cli.main import main
from wmr_drive.config import ConfigError, load
from wmr_drive.tools.calibrate.runs import FileMeasurer, SimRunner, prompt_measurement, simulated_truth
from wmr_drive.tools.calibrate.umbmark import RunEnd, UmbmarkOptions, run_umbmark
from wmr_drive.tools.calibrate.umbmark_formulas import Odometry, return_error, square_points, umbmark_correction

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "sim.yaml")
# Few, short runs: the CLI path end to end (the acceptance figures are the benchmark's, 20 seeds).
QUICK = ["--runs", "1", "--straight-runs", "1", "--passes", "3", "--min-passes", "2", "--side", "1.0",
         "--distance", "1.0", "--speed", "0.3", "--no-baseline"]


def _calibrate(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any]]:
    code = main(["calibrate", "--config", CONFIG, "--set", "sim.right_wheel_radius_m=0.09",
                 "--set", "sim.track_half_width_m=0.3296", "umbmark", *QUICK, "--json", *args])
    return code, json.loads(capsys.readouterr().out)


def test_from_truth_finds_a_worn_wheel_and_a_wide_track_without_noise(capsys: pytest.CaptureFixture[str],
                                                                     tmp_path: Path) -> None:
    record = tmp_path / "measured.json"
    code, out = _calibrate(capsys, "--from-truth", "--record", str(record))
    assert code == 0
    assert out["start"] == {"right_radius_multiplier": 1.0, "left_radius_multiplier": 1.0,
                            "track_half_width_m": 0.32}
    # Truth: C_r = 0.818 (18 % off), l_a 3 % wider; no slip noise: the errors are the method's.
    assert max(abs(e) for e in out["error_fraction"].values()) < 2e-4
    assert out["runs"] == len(out["passes"]) * (1 + 2)
    # Pass 1 saw the 3 % track (alpha ~ 2.7 deg): it is left out of the mean.
    assert abs(out["passes"][0]["alpha_rad"]) > 0.02 > max(abs(p["alpha_rad"]) for p in out["passes"][1:])
    # The same measurements from a file give the same calibration (the runs are deterministic).
    code2, replay = _calibrate(capsys, "--measurements", str(record))
    assert code2 == 0
    assert replay["result"] == out["result"]
    assert len(json.loads(record.read_text())["measurements"]) == out["runs"]


def test_measurements_for_the_wrong_run_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("- {run: pass 1 CW 1/1, x_m: 0.1, y_m: 0.0}\n", encoding="utf-8")
    measurer = FileMeasurer(str(path))
    with pytest.raises(ConfigError, match="is for 'pass 1 CW 1/1', the run is 'pass 1 straight 1/1'"):
        measurer.measure("pass 1 straight 1/1", RunEnd((1.0, 0.0)))
    path.write_text("[[1.0, 0.0]]\n", encoding="utf-8")
    measurer = FileMeasurer(str(path))
    assert measurer.measure("any", RunEnd((1.0, 0.0))) == (1.0, 0.0)
    with pytest.raises(ConfigError, match="no measurement left for next"):
        measurer.measure("next", RunEnd((1.0, 0.0)))


def test_the_prompt_asks_again_until_it_gets_two_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    answers = iter(["", "1.0", "x y", "0.98, -0.05"])
    got = prompt_measurement("pass 1 straight 1/3", RunEnd((1.0, 0.001)), ask=lambda _prompt: next(answers))
    assert got == (0.98, -0.05)
    assert capsys.readouterr().out.count("two numbers") == 3


def test_with_slip_noise_the_passes_are_averaged_and_stop_at_the_noise() -> None:
    cfg = load(CONFIG, ["sim.right_wheel_radius_m=0.09", "sim.slip_noise_m=2.5e-5"])
    opts = UmbmarkOptions(side_m=1.0, distance_m=1.0, speed_m_s=0.3, runs=3, straight_runs=2, max_passes=3,
                          min_passes=2, baseline=False)

    class Truth:
        def measure(self, label: str, end: RunEnd) -> tuple[float, float]:
            assert end.truth is not None
            return end.truth

    report = run_umbmark(SimRunner(cfg, seed=5), Truth(), Odometry(1.0, 1.0, 0.32), opts)
    assert report.result is not None
    estimates = [u.corrected for _, u in report.passes if max(abs(u.alpha_rad), abs(u.beta_rad)) < opts.linear_rad]
    assert report.averaged == len(estimates) >= 2
    mean_r = sum(e.right_radius_multiplier for e in estimates) / len(estimates)
    assert report.result.right_radius_multiplier == pytest.approx(mean_r)
    errors = report.result.relative_to(simulated_truth(cfg))
    assert max(abs(e) for e in errors) < 0.01  # short runs, few of them: 1 % (the benchmark checks 0.5 %)
    assert report.e_max_after_m is not None and report.e_max_after_m < 0.1


def test_a_config_without_a_simulator_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "real.yaml"
    cfg.write_text("robot: {id: r1}\n", encoding="utf-8")
    assert main(["calibrate", "--config", str(cfg), "umbmark", "--from-truth"]) == 2
    assert "has none" in capsys.readouterr().err


def test_the_simulated_truth_stays_put_while_the_runs_change_the_belief() -> None:
    # sim.track_half_width_m unset means "the believed one": the runner pins it first, or a run
    # with a new believed l_a would move the simulated track with it and UMBmark could never fail.
    cfg = load(CONFIG, [])
    runner = SimRunner(cfg)
    believed = Odometry(1.0, 1.0, 0.32 * 0.99)
    ends = {}
    for direction in ("cw", "ccw"):
        spec = {"kind": "waypoints", "points": [list(p) for p in square_points(1.0, direction)], "speed": 0.3}
        ends[direction] = runner.drive(spec, believed, direction)
    result = umbmark_correction([return_error(ends["cw"].truth, ends["cw"].odometry)],
                                [return_error(ends["ccw"].truth, ends["ccw"].odometry)], 1.0, believed)
    # Believed track 1 % short: every turn is 1 % short of pi/2 (alpha > 0), and UMBmark says so.
    assert math.degrees(result.alpha_rad) == pytest.approx(90.0 * (1.0 - 0.99), abs=0.02)
    assert result.corrected.track_half_width_m == pytest.approx(0.32, rel=2e-4)


def test_live_runs_drive_the_robot_in_real_time_and_take_the_operator_s_measurements(tmp_path: Path) -> None:
    # The config's robot in real time (here the embedded simulator on a virtual bus: the same path
    # as real drives), the operator confirming each placement and typing each measured end.
    import uuid

    from wmr_drive.tools.calibrate.live import LiveRunner

    cfg = load(CONFIG, [f"bus.channel=wmr-live-{uuid.uuid4().hex[:8]}", "telemetry.enabled=false",
                        "sim.right_wheel_radius_m=0.09"])
    placed: list[str] = []
    runner = LiveRunner(cfg, placed.append, settle_s=0.3)
    spec = {"kind": "line", "start": [0.0, 0.0], "end": [0.3, 0.0], "speed": 0.3}
    end = runner.drive(spec, Odometry(1.0, 1.0, 0.32), "pass 1 straight 1/1")
    assert placed == ["pass 1 straight 1/1"]
    assert end.truth is None  # a real robot's truth is the tape measure's
    assert end.odometry == pytest.approx((0.3, 0.0), abs=0.01)  # it drove the line on odometry
    # The operator's measured end, typed at the prompt.
    measured = prompt_measurement("pass 1 straight 1/1", end, ask=lambda _q: "0.2728 -0.0311")
    assert measured == (0.2728, -0.0311)
