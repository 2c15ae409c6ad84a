"""The simulated pose-fix source: timing, noise, outliers, lever arm, frame scale; and on the robots."""

from __future__ import annotations

import math
import statistics
from dataclasses import replace

import can
import pytest

from sim_bus.pose_fixes import FrameShift, PoseFixParams, PoseFixSource, SimFix
from sim_bus.roboclaw import RoboclawSimParams, RoboclawSimRobot
from sim_bus.robot import SimParams, SimRobot

EXACT = PoseFixParams(sigma_xy_m=0.0, latency_s=0.0)


def _drive(params: PoseFixParams, seconds: float, *, speed_m_s: float = 0.1, omega_rad_s: float = 0.0,
           step_s: float = 0.01) -> list[SimFix]:
    """A pose moving at (speed, omega) from the origin, sampled every step_s; all fixes released."""
    source = PoseFixSource(params)
    out: list[SimFix] = []
    n = round(seconds / step_s)
    for k in range(n + 1):
        t = k * step_s
        source.observe(t, _pose(t, speed_m_s, omega_rad_s))
        out.extend(source.take_due(t))
    out.extend(source.take_due(math.inf))
    return out


def _pose(t: float, v: float, w: float) -> tuple[float, float, float]:
    if w == 0.0:
        return (v * t, 0.0, 0.0)
    return (v / w * math.sin(w * t), v / w * (1.0 - math.cos(w * t)), w * t)


def test_fixes_come_at_the_rate_between_start_and_stop() -> None:
    fixes = _drive(replace(EXACT, rate_hz=5.0, start_s=2.0, stop_s=6.0), 10.0)
    assert [round(f.true_capture_s, 9) for f in fixes] == [round(2.0 + 0.2 * k, 9) for k in range(20)]


def test_capture_instants_between_samples_see_the_interpolated_truth() -> None:
    # Phase 3 ms: every capture falls between two 10 ms samples of a pose on a 1 m circle.
    fixes = _drive(replace(EXACT, phase_s=0.003, sigma_theta_rad=0.0), 20.0, speed_m_s=0.5, omega_rad_s=0.5)
    assert len(fixes) == 100
    for f in fixes:
        x, y, th = _pose(f.true_capture_s, 0.5, 0.5)
        assert math.hypot(f.x_m - x, f.y_m - y) < 2e-5  # v * omega * dt^2 / 8 ~ 3 micrometres
        assert f.theta_rad is not None
        assert abs(math.remainder(f.theta_rad - th, 2 * math.pi)) < 1e-9


def test_latency_jitter_and_clock_offset() -> None:
    params = replace(EXACT, latency_s=0.2, jitter_s=0.05, clock_offset_s=-0.05, seed=3)
    fixes = _drive(params, 30.0)
    delays = [f.t_release_s - f.true_capture_s for f in fixes]
    assert all(0.15 - 1e-9 <= d <= 0.25 + 1e-9 for d in delays)
    assert statistics.pstdev(delays) == pytest.approx(0.05 / math.sqrt(3.0), rel=0.25)  # uniform +-jitter
    assert all(f.t_capture_s == pytest.approx(f.true_capture_s - 0.05, abs=1e-12) for f in fixes)
    # Fixes are delivered in order of arrival, which may differ from the capture order.
    releases = [f.t_release_s for f in fixes]
    assert releases == sorted(releases)


def test_out_of_order_arrival_when_the_jitter_exceeds_the_period() -> None:
    fixes = _drive(replace(EXACT, rate_hz=10.0, latency_s=0.3, jitter_s=0.2, seed=1), 20.0)
    captures = [f.true_capture_s for f in fixes]
    assert captures != sorted(captures)
    assert sorted(captures) == pytest.approx([0.1 * k for k in range(len(captures))])


def test_position_noise_has_the_configured_sigma_and_is_reported() -> None:
    fixes = _drive(replace(EXACT, rate_hz=50.0, sigma_xy_m=0.01, seed=7), 40.0)
    ex = [f.x_m - 0.1 * f.true_capture_s for f in fixes]
    ey = [f.y_m for f in fixes]
    assert len(ex) == 2001
    for e in (ex, ey):
        assert abs(statistics.fmean(e)) < 4 * 0.01 / math.sqrt(len(e))
        assert statistics.pstdev(e) == pytest.approx(0.01, rel=0.06)
    assert {f.std_xy_m for f in fixes} == {0.01}
    assert {f.theta_rad for f in fixes} == {None}
    stated = _drive(replace(EXACT, sigma_xy_m=0.01, std_xy_m=0.005), 1.0)
    assert {f.std_xy_m for f in stated} == {0.005}


def test_outliers_have_their_fraction_and_size() -> None:
    fixes = _drive(replace(EXACT, rate_hz=50.0, outlier_fraction=0.05, outlier_m=0.5, seed=11), 100.0)
    outliers = [f for f in fixes if f.outlier]
    assert 0.03 < len(outliers) / len(fixes) < 0.07
    for f in fixes:
        err = math.hypot(f.x_m - 0.1 * f.true_capture_s, f.y_m)
        assert err == pytest.approx(0.5 if f.outlier else 0.0, abs=1e-9)


def test_lever_arm_and_frame_scale() -> None:
    params = replace(EXACT, lever_arm_m=(0.15, 0.05), frame_scale=1.01, sigma_theta_rad=0.0)
    for f in _drive(params, 20.0, speed_m_s=0.2, omega_rad_s=0.3):
        x, y, th = _pose(f.true_capture_s, 0.2, 0.3)
        mx = x + 0.15 * math.cos(th) - 0.05 * math.sin(th)
        my = y + 0.15 * math.sin(th) + 0.05 * math.cos(th)
        assert (f.x_m, f.y_m) == pytest.approx((1.01 * mx, 1.01 * my), abs=2e-5)


def test_the_first_fixes_are_displaced_by_the_first_offset() -> None:
    fixes = _drive(replace(EXACT, first_offset_m=(0.5, -0.2), first_offset_count=2), 2.0)
    for i, f in enumerate(fixes):
        x, y, _ = _pose(f.true_capture_s, 0.1, 0.0)
        offset = (0.5, -0.2) if i < 2 else (0.0, 0.0)
        assert (f.x_m - x, f.y_m - y) == pytest.approx(offset, abs=2e-5)


def test_from_the_frame_shift_on_the_fixes_are_in_the_moved_frame() -> None:
    shift = FrameShift(at_s=4.0, x_m=0.3, y_m=-0.1, theta_rad=0.2)
    fixes = _drive(replace(EXACT, sigma_theta_rad=0.0, frame_shift=shift), 8.0, speed_m_s=0.2, omega_rad_s=0.3)
    assert any(f.true_capture_s < 4.0 for f in fixes) and any(f.true_capture_s >= 4.0 for f in fixes)
    for f in fixes:
        x, y, th = _pose(f.true_capture_s, 0.2, 0.3)
        if f.true_capture_s >= 4.0:
            c, s = math.cos(0.2), math.sin(0.2)
            x, y, th = c * x - s * y + 0.3, s * x + c * y - 0.1, th + 0.2
        assert (f.x_m, f.y_m) == pytest.approx((x, y), abs=2e-5)
        assert f.theta_rad is not None and math.remainder(f.theta_rad - th, math.tau) == pytest.approx(0.0, abs=1e-6)


def test_the_same_seed_gives_the_same_fixes() -> None:
    params = replace(PoseFixParams(), jitter_s=0.02, outlier_fraction=0.1, sigma_theta_rad=0.01, seed=5)
    assert _drive(params, 10.0) == _drive(params, 10.0)
    assert _drive(params, 10.0) != _drive(replace(params, seed=6), 10.0)


@pytest.mark.parametrize(("field", "value"), [("rate_hz", 0.0), ("sigma_xy_m", -1.0), ("outlier_fraction", 2.0),
                                              ("stop_s", 0.0), ("frame_scale", math.inf),
                                              ("first_offset_count", -1)])
def test_bad_parameters_are_refused(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        replace(PoseFixParams(), **{field: value})


def test_a_jump_of_the_robot_is_not_interpolated_across() -> None:
    source = PoseFixSource(replace(EXACT, phase_s=0.005))
    source.observe(0.0, (0.0, 0.0, 0.0))
    source.moved(0.1, (5.0, 0.0, 0.0))  # the 0.005 s capture still sees the pose before the jump
    source.observe(0.2, (5.0, 0.0, 0.0))
    source.observe(0.3, (5.0, 0.0, 0.0))
    xs = [f.x_m for f in source.take_due(1.0)]
    assert xs == [0.0, 5.0]


def test_the_can_and_the_roboclaw_robots_deliver_fixes_from_their_truth() -> None:
    params = replace(EXACT, latency_s=0.1, phase_s=0.003)
    bus = can.Bus(interface="virtual", channel="test-pose-fixes-can", receive_own_messages=False)
    try:
        robots: list[SimRobot | RoboclawSimRobot] = [
            SimRobot(SimParams(start_pose=(1.0, 2.0, 0.5), pose_fixes=params), bus),
            RoboclawSimRobot(RoboclawSimParams(start_pose=(1.0, 2.0, 0.5), pose_fixes=params)),
        ]
        for robot in robots:
            robot.advance_to(1.0)
            fixes = robot.take_fixes()
            # Captured at 0.003 + 0.2 k, arrived 0.1 s later: those with arrival <= 1.0 s.
            assert [round(f.true_capture_s, 6) for f in fixes] == [0.003, 0.203, 0.403, 0.603, 0.803]
            assert all((f.x_m, f.y_m) == pytest.approx((1.0, 2.0)) for f in fixes)
            assert robot.take_fixes() == []
        assert SimRobot(SimParams(), bus).take_fixes() == []
    finally:
        bus.shutdown()
