"""Limiter (docs/controllers.md §7): body and wheel limits keep the curvature, acceleration limit, NaN guard."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter

GEO = DiffDriveGeometry(0.11, 0.32)
DT = 0.01


def _limiter(wheel: float = 20.0, accel: float = 1e9, v: float = 100.0, omega: float = 100.0) -> Limiter:
    return Limiter(GEO, wheel_speed_rad_s=wheel, wheel_accel_rad_s2=accel, linear_speed_m_s=v,
                   angular_speed_rad_s=omega)  # fmt: skip


def test_commands_within_all_limits_pass_unchanged() -> None:
    res = _limiter().apply(3.0, -2.0, DT)
    assert (res.right_rad_s, res.left_rad_s, res.saturated, res.fault) == (3.0, -2.0, False, None)


def test_a_saturated_wheel_scales_both_and_keeps_the_curvature() -> None:
    res = _limiter(wheel=20.0).apply(30.0, 15.0, DT)
    assert (res.right_rad_s, res.left_rad_s) == pytest.approx((20.0, 10.0))  # both * 2/3: ratio 2 kept
    assert res.saturated


def test_linear_speed_limit_scales_both_wheels() -> None:
    res = _limiter(v=1.0).apply(20.0, 20.0, DT)
    # v = 0.11 * 20 = 2.2 m/s > 1 m/s: both wheels * 1/2.2 -> 9.0909 rad/s.
    assert (res.right_rad_s, res.left_rad_s) == pytest.approx((1.0 / 0.11, 1.0 / 0.11))
    assert res.saturated


def test_angular_speed_limit_scales_both_wheels() -> None:
    res = _limiter(omega=1.0).apply(10.0, 0.0, DT)
    # omega = 0.11 * 10 / 0.64 = 1.71875 rad/s > 1: factor 1/1.71875 -> right 5.8182, left 0.
    assert res.right_rad_s == pytest.approx(10.0 / 1.71875)
    assert res.left_rad_s == 0.0
    _v, omega = GEO.forward(res.right_rad_s, res.left_rad_s)
    assert omega == pytest.approx(1.0)


def test_acceleration_from_rest_keeps_the_target_curvature() -> None:
    lim = _limiter(accel=100.0)
    res = lim.apply(10.0, 5.0, DT)
    # 100 rad/s^2 * 0.01 s = 1 rad/s per period on the faster wheel: lambda = 0.1 -> (1, 0.5).
    assert (res.right_rad_s, res.left_rad_s) == pytest.approx((1.0, 0.5))
    assert res.saturated
    res = lim.apply(10.0, 5.0, DT)
    assert (res.right_rad_s, res.left_rad_s) == pytest.approx((2.0, 1.0))


def test_braking_is_limited_and_keeps_the_current_arc() -> None:
    lim = _limiter(accel=100.0)
    lim.reset(10.0, 5.0)
    res = lim.ramp_to_zero(DT)
    # No lambda * (0, 0) is within reach, so it moves toward (0, 0) by 1 rad/s on the faster wheel.
    assert (res.right_rad_s, res.left_rad_s) == pytest.approx((9.0, 4.5))


def test_a_curvature_change_beyond_reach_moves_straight_toward_the_target() -> None:
    lim = _limiter(accel=100.0)
    lim.reset(10.0, 10.0)
    res = lim.apply(20.0, 10.0, DT)
    # lambda * (20, 10) cannot stay within 1 rad/s of (10, 10) on both wheels: step toward it.
    assert (res.right_rad_s, res.left_rad_s) == pytest.approx((11.0, 10.0))


def test_controlled_stop_reaches_rest_within_the_acceleration_limit() -> None:
    lim = _limiter(accel=50.0)  # 0.5 rad/s per period
    lim.reset(8.0, -4.0)
    previous = (8.0, -4.0)
    periods = 0
    while not lim.at_rest and periods < 100:
        res = lim.ramp_to_zero(DT)
        periods += 1
        assert abs(res.right_rad_s - previous[0]) <= 0.5 + 1e-12
        assert abs(res.left_rad_s - previous[1]) <= 0.5 + 1e-12
        assert res.right_rad_s == pytest.approx(-2.0 * res.left_rad_s)  # the arc is kept
        previous = (res.right_rad_s, res.left_rad_s)
    assert lim.at_rest
    assert periods == 16  # 8 rad/s at 0.5 rad/s per period


@pytest.mark.parametrize(("right", "left"), [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)])
def test_a_non_finite_command_faults_and_outputs_zero(right: float, left: float) -> None:
    lim = _limiter(accel=10.0)
    lim.reset(5.0, 5.0)
    res = lim.apply(right, left, DT)
    assert (res.right_rad_s, res.left_rad_s) == (0.0, 0.0)  # zero now, not a ramp
    assert res.fault is not None and "non-finite" in res.fault
    assert lim.at_rest


@pytest.mark.parametrize("dt", [math.nan, 0.0, -0.01])
def test_a_bad_period_faults(dt: float) -> None:
    res = _limiter().apply(1.0, 1.0, dt)
    assert res.fault is not None and res.fault.startswith("dt_s")
    assert (res.right_rad_s, res.left_rad_s) == (0.0, 0.0)


def test_invalid_limits_are_rejected_naming_the_field() -> None:
    with pytest.raises(ValueError, match="wheel_accel_rad_s2"):
        Limiter(GEO, 20.0, 0.0, 1.5, 6.0)
    with pytest.raises(ValueError, match="angular_speed_rad_s"):
        Limiter(GEO, 20.0, 100.0, 1.5, math.nan)


def test_random_commands_always_respect_every_limit() -> None:
    rng = np.random.default_rng(7)
    wheel, accel, v_max, w_max = 20.0, 100.0, 1.5, 6.0
    lim = Limiter(GEO, wheel, accel, v_max, w_max)
    last = (0.0, 0.0)
    for _ in range(5000):
        target = rng.uniform(-200, 200, size=2) * (10.0 ** rng.uniform(-3, 0))
        res = lim.apply(float(target[0]), float(target[1]), DT)
        r, lft = res.right_rad_s, res.left_rad_s
        v, omega = GEO.forward(r, lft)
        assert res.fault is None
        assert abs(r) <= wheel + 1e-9 and abs(lft) <= wheel + 1e-9
        assert abs(v) <= v_max + 1e-9 and abs(omega) <= w_max + 1e-9
        assert abs(r - last[0]) <= accel * DT + 1e-9 and abs(lft - last[1]) <= accel * DT + 1e-9
        last = (r, lft)
