"""wmr_drive.tools.run_metrics on hand-built logs with hand-derived answers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.tools.run_metrics import (
    FLOAT_COLUMNS,
    RunLog,
    average_wheel_speeds,
    body_velocity,
    convergence_time_s,
    ground_truth_errors,
    limits,
    load_run_csv,
    motion_window,
    run_metrics,
    settling_time_s,
    steady_value,
    tracking_errors,
    trajectory_start_index,
)

DT_S = 0.01
PAPER = DiffDriveGeometry(wheel_radius_m=0.11, track_half_width_m=0.32)


def _t(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s / DT_S) + 1) * DT_S


def test_exponential_error_converges_below_threshold_at_tau_ln_ratio() -> None:
    t = _t(20.0)
    error = 0.1 * np.exp(-t / 2.0)
    # 0.1 e^(-t/2) = 0.01  =>  t = 2 ln 10 = 4.6052 s; sampled every 10 ms: the first sample at or after it.
    assert convergence_time_s(t, error, 0.01) == pytest.approx(2.0 * math.log(10.0), abs=DT_S)


def test_convergence_is_measured_from_the_first_sample_time() -> None:
    t = _t(20.0) + 3.0  # the log starts at 3 s
    error = 0.1 * np.exp(-(t - 3.0) / 2.0)
    assert convergence_time_s(t, error, 0.01) == pytest.approx(2.0 * math.log(10.0), abs=DT_S)


def test_an_error_that_never_leaves_the_band_converges_at_zero() -> None:
    t = _t(1.0)
    assert convergence_time_s(t, np.full_like(t, 0.002), 0.01) == 0.0


def test_an_error_outside_the_band_at_the_end_never_converges() -> None:
    t = _t(10.0)
    assert convergence_time_s(t, 0.001 * t, 0.005) is None  # 1 mm/s ramp passes 5 mm at 5 s and stays out


def test_convergence_counts_from_the_last_excursion_not_the_first_entry() -> None:
    t = _t(10.0)
    error = np.where((t > 2.0) & (t < 6.0), 0.5, 0.0)  # inside, then out from 2.01 s to 5.99 s, back in
    error[0] = 1.0
    # Back inside for good at the first sample >= 6.0 s (the last excursion is at 5.99 s).
    assert convergence_time_s(t, error, 0.1) == pytest.approx(6.0, abs=1e-9)


def test_negative_errors_count_by_magnitude() -> None:
    t = _t(20.0)
    assert convergence_time_s(t, -0.1 * np.exp(-t / 2.0), 0.01) == pytest.approx(2.0 * math.log(10.0), abs=DT_S)


def test_lost_samples_are_skipped_when_judging_convergence() -> None:
    t = _t(20.0)
    error = 0.1 * np.exp(-t / 2.0)
    error[-50:-40] = np.nan  # a telemetry gap near the end
    assert convergence_time_s(t, error, 0.01) == pytest.approx(2.0 * math.log(10.0), abs=DT_S)


def test_settling_time_is_relative_to_the_steady_value() -> None:
    t = _t(60.0)
    error = 0.025 + 0.1 * np.exp(-t / 2.0)  # a 25 mm steady lag, like the proposed controller's
    # Steady = 25 mm (+ e^-24 of transient in the last 20 %); |0.1 e^(-t/2)| <= 1 mm  =>  t = 2 ln 100 = 9.21 s.
    assert settling_time_s(t, error, 1e-3) == pytest.approx(2.0 * math.log(100.0), abs=DT_S)
    assert convergence_time_s(t, error, 0.01) is None  # never below 1 cm: the lag is 2.5 cm


def test_steady_value_is_the_mean_of_the_last_fifth() -> None:
    assert steady_value(np.arange(10.0)) == pytest.approx(8.5)  # last 2 of 10: (8 + 9) / 2
    assert steady_value(np.array([1.0, 2, 3, 4, 5, 6, 7, 8, np.nan, 10])) == 10.0  # last 2: the NaN is skipped
    assert math.isnan(steady_value(np.array([])))


def test_trajectory_starts_at_the_first_tracking_row() -> None:
    assert trajectory_start_index(["STARTING", "STARTING", "TRACKING", "TRACKING"]) == 2
    assert trajectory_start_index(["IDLE", "IDLE"]) == 0


def test_motion_window_ends_one_row_after_the_reference_reaches_its_end() -> None:
    x_ref = np.minimum(np.arange(200), 100) * 0.001  # moves on rows 0..100, at rest from row 100
    # The last change is between rows 99 and 100: the window is rows [start, 101).
    assert motion_window(x_ref, np.zeros(200)) == (0, 101)
    assert motion_window(x_ref, np.zeros(200), start_index=10) == (10, 101)


def test_a_reference_that_never_moves_gives_the_rest_of_the_log() -> None:
    assert motion_window(np.ones(50), np.ones(50), start_index=5) == (5, 50)


def test_body_velocity_follows_eq_7() -> None:
    right, left = np.array([10.0, 10.0]), np.array([10.0, -10.0])
    v, omega = body_velocity(right, left, PAPER)
    # Equal: v = 0.11 * 10 = 1.1 m/s, omega = 0. Opposite: v = 0, omega = 2 * 1.1 / (2 * 0.32) = 3.4375 rad/s.
    np.testing.assert_allclose(v, [1.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(omega, [0.0, 3.4375], atol=1e-12)
    worn = DiffDriveGeometry(0.11, 0.32, right_radius_multiplier=0.818)
    v_worn, _ = body_velocity(np.array([10.0]), np.array([10.0]), worn)
    assert v_worn[0] == pytest.approx((0.818 * 0.11 * 10 + 0.11 * 10) / 2)  # 0.9999 m/s


def test_tracking_errors_follow_the_spec_frames() -> None:
    zero = np.zeros(1)
    along, cross, dist, heading = tracking_errors(zero, zero, zero, np.array([1.0]), np.array([2.0]), zero)
    # Heading 0: along = dx = 1, cross = dy = 2, distance = sqrt(5).
    assert (along[0], cross[0], dist[0]) == pytest.approx((1.0, 2.0, math.sqrt(5.0)))
    along, cross, _, _ = tracking_errors(zero, zero, np.array([math.pi / 2]), np.array([1.0]), np.array([2.0]), zero)
    # Heading +90°: along = sin·dy = 2, cross = -sin·dx = -1 (the reference is to the robot's right).
    assert (along[0], cross[0]) == pytest.approx((2.0, -1.0))
    _, _, _, heading = tracking_errors(zero, zero, np.array([-3.0]), zero, zero, np.array([3.0]))
    assert heading[0] == pytest.approx(6.0 - 2.0 * math.pi)  # wrap(3 - (-3)) = -0.2832 rad


def test_limits_and_averages_ignore_lost_samples() -> None:
    values = np.array([np.nan, -1.0, 4.0, np.nan, 2.0])
    assert limits(values) == (-1.0, 4.0)
    assert all(math.isnan(v) for v in limits(np.array([np.nan])))
    assert average_wheel_speeds(values, np.array([1.0, 3.0, np.nan, 5.0, 7.0])) == pytest.approx((5.0 / 3.0, 4.0))


def _straight_log(n_move: int = 300, n_rest: int = 100, offset_m: float = 0.0, truth_offset_m: float = 0.0) -> RunLog:
    """A robot driving +x at 0.11 m/s (1 rad/s wheels), `offset_m` behind a reference that stops."""
    n = 2 + n_move + n_rest
    t = np.arange(n) * DT_S
    travel = np.minimum(np.maximum(np.arange(n) - 2, 0), n_move) * DT_S * 0.11
    x_ref = travel.copy()
    x = np.maximum(x_ref - offset_m, 0.0)
    cols = {c: np.zeros(n) for c in FLOAT_COLUMNS}
    cols.update(t_s=t, x_m=x, x_ref_m=x_ref, along_track_m=x_ref - x, distance_m=x_ref - x)
    wheel = np.where((np.arange(n) >= 2) & (np.arange(n) < 2 + n_move), 1.0, 0.0)
    cols.update(right_rad_s=wheel, left_rad_s=wheel)
    cols.update(true_x_m=x + truth_offset_m, true_y_m=np.zeros(n), true_theta_rad=np.zeros(n))
    return RunLog(cols, ("STARTING",) * 2 + ("TRACKING",) * (n - 2))


def test_run_metrics_of_a_straight_drive() -> None:
    m = run_metrics(_straight_log(offset_m=0.005, truth_offset_m=0.002), PAPER)
    assert m.start_t_s == pytest.approx(0.02)  # first TRACKING row
    # The reference moves on rows 2..302 (at rest from row 302): the window is rows 2..302, t = 0.02..3.02 s.
    assert m.motion_end_t_s == pytest.approx(3.02)
    assert m.steady_along_m == pytest.approx(0.005)
    assert m.v_max_m_s == pytest.approx(0.11)  # 1 rad/s * 0.11 m
    assert m.right_avg_rad_s == pytest.approx(300 / 301)  # 1 rad/s on 300 of the window's 301 rows
    assert (m.theta_min_rad, m.theta_max_rad) == (0.0, 0.0)
    assert m.truth["odom_vs_truth_end_m"] == pytest.approx(0.002)
    assert m.converge_distance_s == 0.0  # 5 mm never exceeds 1 cm


def test_ground_truth_errors_are_empty_without_truth_columns() -> None:
    log = _straight_log()
    cols = {k: v for k, v in log.columns.items() if not k.startswith("true_")}
    assert ground_truth_errors(RunLog(cols, log.state)) == {}


def test_a_record_csv_with_empty_cells_loads_with_nan_and_no_truth(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    header = ",".join((*FLOAT_COLUMNS, "state"))
    full = ",".join(["0.5"] * len(FLOAT_COLUMNS))
    gap = ",".join(["0.5"] * 11 + [""] * 4)  # the wheels part of this cycle was lost
    path.write_text(f"{header}\n{full},TRACKING\n{gap},TRACKING\n", encoding="utf-8")
    log = load_run_csv(path)
    assert len(log) == 2 and not log.has_truth
    assert log["right_rad_s"][0] == 0.5 and math.isnan(log["right_rad_s"][1])
    assert log.state == ("TRACKING", "TRACKING")


def test_a_csv_without_the_run_columns_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(ValueError, match="not a run log"):
        load_run_csv(path)


def test_x_and_y_errors_are_the_paper_s_axes_with_their_convergence_and_peak() -> None:
    log = _straight_log(offset_m=0.02)  # 2 cm behind, but only once x_ref exceeds 2 cm
    cols = dict(log.columns)
    t = cols["t_s"]
    y_err = 0.05 * np.exp(-(t - 0.02) / 0.5) * (t >= 0.02)  # a lateral error decaying from 5 cm
    cols["y_m"] = cols["y_ref_m"] - y_err
    m = run_metrics(RunLog(cols, log.state), PAPER)
    assert m.x_err_peak_m == pytest.approx(0.02)
    assert m.converge_x_s is None  # still 2 cm behind at the end of the motion window
    assert m.y_err_peak_m == pytest.approx(0.05) and m.y_err_peak_t_s == pytest.approx(0.0)
    assert m.converge_y_s == pytest.approx(0.5 * math.log(5.0), abs=0.011)  # 5 cm -> 1 cm
    assert 0.0 < m.steady_y_err_m < 0.05 * math.exp(-2.4 / 0.5)  # the mean over t = 2.4..3.0 s
    assert m.steady_omega_rms_rad_s == 0.0  # equal wheel speeds: no yaw, no "vibration"
