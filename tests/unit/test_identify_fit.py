"""wmr_drive.tools.identify.fit on synthetic wheels with known dead time, lag and gain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.unit.synthetic_wheel import T_S, ramp_limited, steps, t_axis, wheel
from wmr_drive.tools.identify.fit import fit_wheel_dynamics, loop_latency_s, model_output, select_windows


@pytest.mark.parametrize(("tau_s", "delay_s"), [(0.08, 0.03), (0.05, 0.0), (0.12, 0.047), (0.03, 0.105)])
def test_exact_wheel_gives_its_dead_time_lag_and_gain(tau_s: float, delay_s: float) -> None:
    u = steps([0.0, 4.0, 8.0, 2.0, -6.0, 0.0, 5.0])
    y = wheel(u, tau_s=tau_s, delay_s=delay_s, gain=0.93)
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)
    assert fit.total_delay_s == pytest.approx(T_S + delay_s, abs=0.002)  # one period is the loop's
    assert fit.delay_s == pytest.approx(delay_s, abs=0.002)
    assert fit.time_constant_s == pytest.approx(tau_s, rel=0.02)
    assert fit.gain == pytest.approx(0.93, rel=0.01)
    assert fit.one_step_rms_rad_s < 0.01
    assert fit.fit_rms_rad_s < 0.02
    assert fit.samples > 600


def test_loop_latency_per_drive_type() -> None:
    assert loop_latency_s("odrive", 0.01) == pytest.approx(0.01)
    assert loop_latency_s("cia402", 0.02) == pytest.approx(0.04)  # two periods of a 50 Hz loop
    assert loop_latency_s(None, 0.01) == pytest.approx(0.01)


def test_loop_latency_is_taken_off_and_never_below_zero() -> None:
    u = steps([0.0, 5.0, -5.0, 0.0])
    y = wheel(u, tau_s=0.08, delay_s=0.04)
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=0.025)  # e.g. CiA 402 and more
    assert fit.total_delay_s == pytest.approx(0.05, abs=0.002)
    assert fit.delay_s == pytest.approx(0.025, abs=0.002)
    assert fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=0.1).delay_s == 0.0


def test_noisy_measurement_still_within_a_few_ms_and_20_percent() -> None:
    u = steps([0.0, 3.0, 6.0, 3.0, 0.0, -3.0, -6.0, -3.0, 0.0] * 2)
    y = wheel(u, tau_s=0.08, delay_s=0.03, noise_rad_s=0.05, seed=3)
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)
    assert fit.delay_s == pytest.approx(0.03, abs=0.005)
    assert fit.time_constant_s == pytest.approx(0.08, rel=0.2)
    assert fit.gain == pytest.approx(1.0, rel=0.02)
    assert fit.one_step_rms_rad_s == pytest.approx(0.05 * math.sqrt(1 + 0.88**2), rel=0.3)  # y[k+1] and a·y[k]
    assert fit.fit_rms_rad_s == pytest.approx(0.05, rel=0.3)  # the model runs through the noise


def test_limiter_ramps_are_fitted_against_the_command_sent() -> None:
    u = ramp_limited(steps([0.0, 8.0, -8.0, 0.0, 8.0, 0.0]), accel_rad_s2=100.0)
    assert np.max(np.abs(np.diff(u))) <= 1.0 + 1e-9  # a ramp, not a step
    y = wheel(u, tau_s=0.08, delay_s=0.03)
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)
    assert fit.delay_s == pytest.approx(0.03, abs=0.002)
    assert fit.time_constant_s == pytest.approx(0.08, rel=0.02)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_either_direction_alone(sign: float) -> None:
    u = sign * steps([0.0, 3.0, 7.0, 3.0, 0.0])
    y = wheel(u, tau_s=0.06, delay_s=0.02, gain=1.05)
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)
    assert fit.delay_s == pytest.approx(0.02, abs=0.002)
    assert fit.time_constant_s == pytest.approx(0.06, rel=0.02)
    assert fit.gain == pytest.approx(1.05, rel=0.01)


def test_windows_restrict_the_fit_and_nan_rows_are_skipped() -> None:
    u = steps([0.0, 6.0, 6.0, 6.0, 0.0, 0.0])
    y = wheel(u, tau_s=0.08, delay_s=0.03)
    y_bad = y.copy()
    y_bad[350:380] = np.nan  # lost telemetry, in the middle of a constant stretch
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y_bad, period_s=T_S, loop_latency_s=T_S)
    assert fit.time_constant_s == pytest.approx(0.08, rel=0.02)
    windows = [(90, 200), (390, 500)]
    only = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S, windows=windows)
    assert only.samples == (200 - 1 - 90) + (500 - 1 - 390)
    assert only.delay_s == pytest.approx(0.03, abs=0.002)


def test_a_gap_in_time_breaks_the_regression_rows() -> None:
    u = steps([0.0, 6.0, 0.0, 6.0])
    y = wheel(u, tau_s=0.08, delay_s=0.03)
    t = t_axis(len(u))
    t[200:] += 0.5  # half a second of the record missing
    fit = fit_wheel_dynamics(t, u, y, period_s=T_S, loop_latency_s=T_S)
    whole = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)
    assert fit.samples == whole.samples - 22  # rows k = 199..220: y[k + 1] or a lag (0.2 s + 1) across the gap
    assert fit.time_constant_s == pytest.approx(0.08, rel=0.02)


def test_model_output_follows_the_wheel_from_each_window_start() -> None:
    u = steps([0.0, 5.0, -5.0, 0.0])
    y = wheel(u, tau_s=0.08, delay_s=0.03)
    fit = fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)
    windows = [(80, 180), (280, 380)]
    out = model_output(t_axis(len(u)), u, y, fit, period_s=T_S, windows=windows)
    assert np.isnan(out[:80]).all() and np.isnan(out[180:280]).all()
    assert out[80] == y[80]
    assert np.nanmax(np.abs(out - y)) < 0.05
    assert np.nanmax(np.abs(y[100:180] - y[99:179])) > 0.5  # the windows hold the transients


def test_no_excitation_and_too_few_samples_are_errors() -> None:
    u = np.zeros(300)
    with pytest.raises(ValueError, match="excite"):
        fit_wheel_dynamics(t_axis(300), u, np.zeros(300), period_s=T_S, loop_latency_s=T_S)
    with pytest.raises(ValueError, match="too few"):
        fit_wheel_dynamics(t_axis(20), np.ones(20), np.ones(20), period_s=T_S, loop_latency_s=T_S)
    with pytest.raises(ValueError, match="length"):
        fit_wheel_dynamics(t_axis(20), np.ones(20), np.ones(19), period_s=T_S, loop_latency_s=T_S)


def test_a_response_that_grows_is_no_first_order_lag() -> None:
    u = steps([0.0, 1.0, 0.0, -1.0, 0.0])
    y = np.zeros(len(u))
    for k in range(len(u) - 1):  # a runaway: pole 1.002
        y[k + 1] = 1.002 * y[k] + 0.01 * u[k]
    with pytest.raises(ValueError, match="settle"):
        fit_wheel_dynamics(t_axis(len(u)), u, y, period_s=T_S, loop_latency_s=T_S)


def test_select_windows_around_each_step_merges_overlaps() -> None:
    u = steps([0.0, 4.0, 4.0, 4.1, 4.1, 0.0, -4.0], hold_s=1.0)  # steps at 1 s, 5 s and 6 s
    t = t_axis(len(u))
    windows = select_windows(t, u, min_step_rad_s=1.0, span_s=0.2, before_s=0.3, after_s=1.0)
    # 1 s: from 1.0 - 0.2 - 0.3 to 1.19 + 1.0; 5 s and 6 s overlap: one window 4.5 .. 7.19
    assert windows == [(50, 220), (450, 700)]
    assert select_windows(t, u, min_step_rad_s=5.0) == []
    ramp = ramp_limited(u, accel_rad_s2=20.0)  # 4 rad/s in 0.2 s: still a change within span_s
    assert len(select_windows(t, ramp, min_step_rad_s=1.0)) == 2


def test_select_windows_then_fit_a_record_with_long_quiet_stretches() -> None:
    quiet = [2.0] * 8
    u = steps([0.0, *quiet, 6.0, *quiet, -4.0, *quiet, 0.0])
    y = wheel(u, tau_s=0.08, delay_s=0.03, noise_rad_s=0.03, seed=1)
    t = t_axis(len(u))
    windows = select_windows(t, u, min_step_rad_s=1.5)
    assert len(windows) == 4
    fit = fit_wheel_dynamics(t, u, y, period_s=T_S, loop_latency_s=T_S, windows=windows)
    assert fit.samples < len(u) / 3
    assert fit.delay_s == pytest.approx(0.03, abs=0.005)
    assert fit.time_constant_s == pytest.approx(0.08, rel=0.2)


def test_a_log_sampled_coarser_than_the_loop_counts_one_control_period() -> None:
    # A `record` CSV at 50 Hz of a 100 Hz loop: every other cycle.
    u = steps([0.0, 4.0, 8.0, 0.0, -6.0, 0.0])
    y = wheel(u, tau_s=0.08, delay_s=0.03)
    t = t_axis(len(u))
    fit = fit_wheel_dynamics(t[::2], u[::2], y[::2], period_s=2 * T_S, loop_latency_s=T_S, control_period_s=T_S)
    assert fit.total_delay_s == pytest.approx(0.04, abs=0.001)
    assert fit.delay_s == pytest.approx(0.03, abs=0.001)
    assert fit.time_constant_s == pytest.approx(0.08, rel=0.02)
    out = model_output(t[::2], u[::2], y[::2], fit, period_s=2 * T_S, control_period_s=T_S)
    assert np.nanmax(np.abs(out - y[::2])) < 0.01
    ramps = ramp_limited(u, accel_rad_s2=50.0)  # the 100 Hz ramp seen at 50 Hz: approximately held
    y_ramps = wheel(ramps, tau_s=0.08, delay_s=0.03)
    coarse = fit_wheel_dynamics(t[::2], ramps[::2], y_ramps[::2], period_s=2 * T_S, loop_latency_s=T_S,
                                control_period_s=T_S)
    assert coarse.delay_s == pytest.approx(0.03, abs=0.006)
    assert coarse.time_constant_s == pytest.approx(0.08, rel=0.1)
