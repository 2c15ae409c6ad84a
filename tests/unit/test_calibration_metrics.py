"""The calibration benchmark's figures on hand-made traces (wmr_drive/tools/bench/calibration_metrics.py)."""

from __future__ import annotations

import math

import pytest

from wmr_drive.tools.bench.calibration_metrics import (
    Trace,
    controller_cross_track_m,
    cross_track_m,
    estimate_cross_error_m,
    percentile,
    settle_time_s,
    shift_figures,
    window_stats,
)

DIAGONAL = ((0.0, 0.0), (10.0, 10.0))


def _trace(truth: list[tuple[float, float]], estimate: list[tuple[float, float]]) -> Trace:
    tr = Trace()
    for i, ((x, y), (ex, ey)) in enumerate(zip(truth, estimate, strict=True)):
        tr.t_s.append(float(i))
        tr.true_x_m.append(x)
        tr.true_y_m.append(y)
        tr.est_x_m.append(ex)
        tr.est_y_m.append(ey)
        tr.ref_x_m.append(x)  # the reference point of the instant: used off a line only
        tr.ref_y_m.append(x)
        tr.moving.append(True)
    return tr


def test_cross_track_splits_into_estimate_error_and_controller_error() -> None:
    s = math.sqrt(0.5)
    # Truth 3 mm left of the diagonal, the estimate 1 mm right of it: the controller sees 1 mm,
    # the estimate is 4 mm off the truth across the line; an along-line error counts for nothing.
    truth = [(1.0 - 0.003 * s, 1.0 + 0.003 * s)]
    estimate = [(1.0 + 0.001 * s + 0.5, 1.0 - 0.001 * s + 0.5)]
    tr = _trace(truth, estimate)
    assert cross_track_m(tr, DIAGONAL)[0] == pytest.approx(0.003)
    assert controller_cross_track_m(tr, DIAGONAL)[0] == pytest.approx(0.001)
    assert estimate_cross_error_m(tr, DIAGONAL)[0] == pytest.approx(0.004)


def test_off_a_line_the_distance_to_the_reference_point_and_to_the_estimate() -> None:
    tr = _trace([(3.0, 4.0)], [(3.0, 0.0)])  # reference point (3, 3)
    assert cross_track_m(tr, None)[0] == pytest.approx(1.0)
    assert controller_cross_track_m(tr, None)[0] == pytest.approx(3.0)
    assert estimate_cross_error_m(tr, None)[0] == pytest.approx(4.0)


def test_window_stats_keep_only_the_window_while_moving() -> None:
    tr = _trace([(0.0, 0.0)] * 4, [(0.0, 0.0)] * 4)
    tr.moving[3] = False
    rms, peak = window_stats(tr, [9.0, 3.0, -4.0, 100.0], 1.0, 3.0)
    assert rms == pytest.approx(math.sqrt(12.5))
    assert peak == 4.0
    assert all(math.isnan(v) for v in window_stats(tr, [0.0] * 4, 5.0, 6.0))


def test_settle_time_is_the_first_time_after_the_last_excursion() -> None:
    assert settle_time_s([0.0, 1.0, 2.0, 3.0], [0.5, 0.0, 0.2, 0.0], 0.1) == 3.0
    assert settle_time_s([0.0, 1.0], [0.0, 0.5], 0.1) == math.inf


def test_percentile_interpolates_and_sorts_inf_last() -> None:
    assert percentile([3.0, 1.0, 2.0], 0.5) == 2.0
    assert percentile([1.0, 2.0], 0.25) == 1.25
    assert percentile([1.0, math.inf], 1.0) == math.inf
    assert math.isnan(percentile([], 0.5))


def _moving_trace(along: list[float], cmd_v: list[float], ref_v: list[float]) -> Trace:
    """A reference on +x at 0.1 m/s per 1 s sample, the truth `along` ahead of it."""
    tr = Trace()
    for i, (a, v, rv) in enumerate(zip(along, cmd_v, ref_v, strict=True)):
        tr.t_s.append(float(i))
        tr.ref_x_m.append(0.1 * i)
        tr.ref_y_m.append(0.0)
        tr.ref_theta_rad.append(0.0)
        tr.true_x_m.append(0.1 * i + a)
        tr.true_y_m.append(0.5)  # across the path: no along-track part
        tr.cmd_v_m_s.append(v)
        tr.ref_v_m_s.append(rv)
        tr.moving.append(True)
    return tr


def test_shift_figures_speed_bounds_up_to_the_final_deceleration_and_along_track_after_first_within() -> None:
    along = [0.0, 0.3, 0.1, 0.015, -0.019, 0.012, 0.025, 0.0]
    cmd_v = [0.1, 0.0, 0.13, 0.11, 0.1, 0.1, 0.05, -0.004]
    ref_v = [0.1, 0.0, 0.05, 0.1, 0.1, 0.1, 0.05, 0.0]  # decelerating from t = 6 s
    f = shift_figures(_moving_trace(along, cmd_v, ref_v), 1.0, 0.1)
    assert f["shift_v_over_path_m_s"] == pytest.approx(0.03)
    assert f["shift_backward_m_s"] == 0.0  # the -4 mm/s at the end settles the arrival: not counted
    assert f["shift_within_after_s"] == 2.0 and f["shift_along_after_m"] == pytest.approx(0.025)
    never = shift_figures(_moving_trace([0.3] * 3, [0.1] * 3, [0.1] * 3), 0.0, 0.1)
    assert never["shift_along_after_m"] == math.inf and never["shift_within_after_s"] == math.inf
