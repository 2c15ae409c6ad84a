"""The figure8 trajectory kind: two tangent circles of opposite direction through the start pose."""

from __future__ import annotations

import math

import pytest

from wmr_drive.core.figure8 import Figure8, figure8
from wmr_drive.core.trajectories import MotionLimits, TrajectoryError
from wmr_drive.runtime.trajectory_specs import Figure8Spec, parse_trajectory

LIMITS = MotionLimits(accel_m_s2=0.5, angular_speed_rad_s=6.0)


def _build(mapping: dict[str, object], start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Figure8:
    spec = parse_trajectory(mapping, max_speed_m_s=1.5, max_angular_speed_rad_s=6.0, max_accel_m_s2=0.5)
    traj = spec.build(start, LIMITS)
    assert isinstance(traj, Figure8)
    return traj


def test_one_loop_is_two_full_circles_of_opposite_direction() -> None:
    traj = _build({"kind": "figure8", "radius": 1.0, "speed": 0.2})
    accel_s = 0.2 / 0.5  # the profile: 0.4 s up to speed and 0.4 s down at 0.5 m/s^2
    assert traj.duration_s == pytest.approx(4 * math.pi / 0.2 + accel_s)
    assert traj.centres == ((0.0, 1.0), (0.0, -1.0))  # ccw first: centre on the left
    half = traj.duration_s / 2
    for t in (0.0, 3.0, 10.0, half - 0.01, half + 0.01, 40.0, traj.duration_s - 0.01):
        ref = traj.sample(t)
        (cx, cy), turn = (traj.centres[0], 1.0) if t < half else (traj.centres[1], -1.0)
        assert math.hypot(ref.x_m - cx, ref.y_m - cy) == pytest.approx(1.0)
        assert ref.omega_rad_s == pytest.approx(turn * ref.v_m_s)  # curvature +-1/D
        # The heading is the tangent of the direction of travel.
        radial = math.cos(ref.theta_rad) * (ref.x_m - cx) + math.sin(ref.theta_rad) * (ref.y_m - cy)
        assert radial == pytest.approx(0.0, abs=1e-12)
    assert traj.sample(10.0).v_m_s == 0.2
    mid = traj.sample(half)
    assert (mid.x_m, mid.y_m) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert mid.theta_rad == pytest.approx(2 * math.pi)


def test_the_speed_ramps_up_and_down_within_the_acceleration_limit() -> None:
    traj = _build({"kind": "figure8", "radius": 1.0, "speed": 0.2})
    assert traj.sample(0.0).v_m_s == 0.0
    assert traj.sample(0.2).v_m_s == pytest.approx(0.1)
    assert traj.sample(0.2).a_m_s2 == pytest.approx(0.5)
    assert traj.sample(0.2).alpha_rad_s2 == pytest.approx(0.5)  # k a on the first (ccw) circle
    assert traj.sample(traj.duration_s - 0.2).v_m_s == pytest.approx(0.1)
    end = traj.sample(traj.duration_s + 1.0)
    assert (end.v_m_s, end.omega_rad_s) == (0.0, 0.0)


def test_the_heading_is_continuous_and_does_not_wind_up_over_loops() -> None:
    traj = _build({"kind": "figure8", "radius": 0.5, "speed": 0.25, "loops": 3})
    dt = 0.01
    prev = traj.sample(0.0).theta_rad
    lo = hi = prev
    for k in range(1, math.ceil(traj.duration_s / dt) + 2):
        th = traj.sample(k * dt).theta_rad
        assert abs(th - prev) <= 0.25 / 0.5 * dt + 1e-9
        lo, hi, prev = min(lo, th), max(hi, th), th
    assert (lo, hi) == pytest.approx((0.0, 2 * math.pi), abs=1e-3)
    assert traj.final_pose == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_cw_first_from_any_start_pose() -> None:
    start = (2.0, -1.0, 0.7)
    traj = _build({"kind": "figure8", "radius": 1.0, "speed": 0.2, "first": "cw"}, start)
    c1, c2 = traj.centres
    # cw first: the first centre on the right of the start heading, the second on the left.
    assert c1 == pytest.approx((2.0 + math.sin(0.7), -1.0 - math.cos(0.7)))
    assert c2 == pytest.approx((2.0 - math.sin(0.7), -1.0 + math.cos(0.7)))
    assert traj.sample(1.0).omega_rad_s == pytest.approx(-0.2)
    ref0 = traj.sample(0.0)
    assert (ref0.x_m, ref0.y_m, ref0.theta_rad) == pytest.approx(start)
    # Half a loop: back at the start point with the heading turned by a full -2 pi.
    assert traj.sample(traj.duration_s / 2).theta_rad == pytest.approx(0.7 - 2 * math.pi)


def test_a_stop_decelerates_along_the_circle_it_is_on() -> None:
    traj = _build({"kind": "figure8", "radius": 1.0, "speed": 0.2})
    stopping = traj.stopping(20.0, LIMITS)
    assert stopping.duration_s == pytest.approx(20.0 + 0.4)
    end = stopping.sample(stopping.duration_s)
    assert math.hypot(end.x_m - 0.0, end.y_m - 1.0) == pytest.approx(1.0)  # still on the first circle


def test_the_speed_is_capped_by_the_yaw_rate_limit() -> None:
    traj = figure8((0.0, 0.0, 0.0), 0.1, 1.0, limits=MotionLimits(angular_speed_rad_s=2.0))
    assert max(traj.sample(0.05 * k).v_m_s for k in range(100)) == pytest.approx(0.2)


@pytest.mark.parametrize(("mapping", "message"), [
    ({"kind": "figure8", "speed": 0.2}, "radius: missing"),
    ({"kind": "figure8", "radius": -1.0, "speed": 0.2}, "radius: expected"),
    ({"kind": "figure8", "radius": 1.0, "speed": 2.0}, "speed: expected at most"),
    ({"kind": "figure8", "radius": 1.0, "speed": 0.2, "loops": 0}, "loops: expected"),
    ({"kind": "figure8", "radius": 0.01, "speed": 0.2}, "radius: speed/radius"),
    ({"kind": "figure8", "radius": 1.0, "speed": 0.2, "first": "up"}, "first"),
    ({"kind": "figure8", "radius": 1.0, "speed": 0.2, "turns": 2}, "turns: unknown field"),
])
def test_bad_figure8_requests_name_the_field(mapping: dict[str, object], message: str) -> None:
    with pytest.raises(TrajectoryError, match=message):
        parse_trajectory(mapping, max_speed_m_s=1.5, max_angular_speed_rad_s=6.0)


def test_the_spec_type() -> None:
    spec = parse_trajectory({"kind": "figure8", "radius": 1, "speed": 0.2})
    assert spec == Figure8Spec(radius=1.0, speed=0.2)
