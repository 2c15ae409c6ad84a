"""Reference trajectories (docs/controllers.md §4): geometry, speed profiles, the limits of the sampled
reference of every kind, and stopping along the path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.core.trajectories import (
    MotionLimits,
    Reference,
    Trajectory,
    TrajectoryError,
    circle,
    circle_start,
    decelerate,
    hold_at,
    line,
)
from wmr_drive.core.waypoints import waypoints

ORIGIN = (0.0, 0.0, 0.0)
LIMITS = MotionLimits(accel_m_s2=0.5, angular_speed_rad_s=1.0, angular_accel_rad_s2=0.5 / 0.32)
RAMP_S = 0.1 / (2 * 0.5)  # at cruise a 0.1 m/s profile lags the velocity step by v / (2 a) = 0.1 s


def _paper_line(limits: MotionLimits = LIMITS) -> Trajectory:
    return line((0.0, 0.0), (10.0, 10.0), 0.1, limits=limits)


def test_paper_line_runs_the_diagonal_with_a_ramp_at_each_end() -> None:
    traj = _paper_line()
    assert traj.kind == "line"
    assert traj.duration_s == pytest.approx(100 * math.sqrt(2) + 0.1 / 0.5)  # 141.42 s + v / a
    assert traj.circle_radius_m is None
    start = traj.sample(0.0)
    assert (start.x_m, start.y_m, start.v_m_s, start.a_m_s2) == (0.0, 0.0, 0.0, 0.5)  # no speed step
    ref = traj.sample(50.0)
    along = 0.1 * (50.0 - RAMP_S)  # 4.99 m along 45 deg
    assert (ref.x_m, ref.y_m) == pytest.approx((along / math.sqrt(2), along / math.sqrt(2)))
    assert ref.theta_rad == pytest.approx(math.pi / 4)
    assert (ref.v_m_s, ref.omega_rad_s, ref.a_m_s2) == (0.1, 0.0, 0.0)
    assert traj.progress(traj.duration_s / 2) == pytest.approx(0.5)


def test_after_the_end_the_reference_holds_the_final_pose_at_rest() -> None:
    traj = _paper_line()
    ref = traj.sample(1000.0)
    assert (ref.x_m, ref.y_m) == (10.0, 10.0)
    assert (ref.v_m_s, ref.omega_rad_s, ref.a_m_s2, ref.alpha_rad_s2) == (0.0, 0.0, 0.0, 0.0)
    assert traj.progress(1000.0) == 1.0
    early = traj.sample(-5.0)  # before the start: clamped to t = 0
    assert (early.x_m, early.y_m) == (0.0, 0.0)
    last = traj.sample(traj.duration_s - 1e-6)
    assert math.hypot(last.x_m - 10.0, last.y_m - 10.0) < 1e-9  # arrives without a position step


def test_sample_fills_the_given_reference_without_allocating() -> None:
    out = Reference()
    assert _paper_line().sample(10.0, out) is out
    assert out.x_m == pytest.approx(0.1 * (10.0 - RAMP_S) / math.sqrt(2))


def test_heading_is_put_on_the_branch_of_the_start_heading() -> None:
    traj = line((0.0, 0.0), (10.0, 10.0), 0.1, theta0_rad=4 * math.pi + 0.1)
    assert traj.sample(1.0).theta_rad == pytest.approx(4 * math.pi + math.pi / 4)


def test_a_zero_length_line_is_rejected() -> None:
    with pytest.raises(TrajectoryError, match=r"^end:"):
        line((1.0, 2.0), (1.0, 2.0), 0.1)


def test_ccw_circle_starts_tangent_with_the_centre_on_the_left_and_ramps_its_yaw_rate() -> None:
    cx, cy, radius, th0 = circle_start(ORIGIN, "ccw", radius_m=2.0)
    assert (cx, cy, radius, th0) == pytest.approx((0.0, 2.0, 2.0, 0.0))
    traj = circle((cx, cy), radius, 0.1, direction="ccw", theta_start_rad=th0, limits=LIMITS)
    assert (traj.circle_radius_m, traj.circle_direction) == (2.0, "ccw")
    assert traj.duration_s == pytest.approx(40 * math.pi + 0.2)  # 2 pi * 2 m / 0.1 m/s + v / a
    start = traj.sample(0.0)
    assert (start.x_m, start.y_m, start.theta_rad, start.omega_rad_s) == pytest.approx((0, 0, 0, 0), abs=1e-15)
    assert start.alpha_rad_s2 == pytest.approx(0.5 / 2.0)  # a / D
    quarter = traj.sample(10 * math.pi + RAMP_S)  # a quarter turn: pi/2 * 2 m at 0.1 m/s, plus the ramp lag
    assert (quarter.x_m, quarter.y_m, quarter.theta_rad) == pytest.approx((2.0, 2.0, math.pi / 2))
    assert quarter.omega_rad_s == pytest.approx(0.05)  # v / D
    end = traj.sample(1e4)
    assert end.theta_rad == pytest.approx(2 * math.pi)  # unwrapped: one full turn
    assert (end.x_m, end.y_m) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_cw_circle_has_its_centre_on_the_right_and_negative_omega() -> None:
    cx, cy, radius, th0 = circle_start((1.0, 1.0, math.pi / 2), "cw", radius_m=2.0)
    traj = circle((cx, cy), radius, 0.1, direction="cw", theta_start_rad=th0, limits=LIMITS)
    # Heading +y from (1, 1): centre on the right at (3, 1); a quarter turn cw reaches (3, 3) heading +x.
    quarter = traj.sample(10 * math.pi + RAMP_S)
    assert (quarter.x_m, quarter.y_m, quarter.theta_rad) == pytest.approx((3.0, 3.0, 0.0), abs=1e-12)
    assert quarter.omega_rad_s == pytest.approx(-0.05)


def test_circle_by_centre_passes_through_the_robot_position() -> None:
    cx, cy, radius, th0 = circle_start(ORIGIN, "ccw", centre=(0.0, 1.0))
    traj = circle((cx, cy), radius, 0.1, turns=0.5, theta_start_rad=th0)
    assert traj.circle_radius_m == pytest.approx(1.0)
    half = traj.sample(traj.duration_s - 1e-9)
    assert (half.x_m, half.y_m) == pytest.approx((0.0, 2.0), abs=1e-8)  # half a turn ccw about (0, 1)
    with pytest.raises(TrajectoryError, match=r"^centre:"):
        circle_start(ORIGIN, "ccw", centre=(0.0, 0.0))


def test_a_tight_circle_is_slowed_to_the_yaw_rate_limit() -> None:
    traj = circle((0.0, 0.5), 0.5, 1.0, limits=LIMITS)  # 1 m/s on 0.5 m would be 2 rad/s
    assert max(abs(traj.sample(t).omega_rad_s) for t in np.linspace(0, traj.duration_s, 500)) <= 1.0 + 1e-12


def _rest_to_rest_s(distance: float, v_max: float, accel: float) -> float:
    """Duration of a rest-to-rest trapezoid (or triangle) over `distance`."""
    if distance * accel >= v_max * v_max:
        return distance / v_max + v_max / accel
    return 2.0 * math.sqrt(distance / accel)


def test_waypoints_stop_at_each_corner_and_turn_on_the_spot() -> None:
    traj = waypoints([(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)], 0.2, limits=LIMITS)
    run_s = 2.0 / 0.2 + 0.2 / 0.5  # each 2 m run from rest to rest: 10.4 s
    spin = _rest_to_rest_s(math.pi / 2, 1.0, 0.5 / 0.32)  # a quarter turn at <= 1 rad/s, 1.5625 rad/s^2
    assert traj.duration_s == pytest.approx(2 * run_s + spin)
    corner = traj.sample(run_s)  # arrived at (2, 0), at rest, about to turn
    assert (corner.x_m, corner.y_m, corner.v_m_s) == pytest.approx((2.0, 0.0, 0.0))
    turning = traj.sample(run_s + spin / 2)  # half-way through the turn, on the spot
    assert (turning.x_m, turning.y_m, turning.v_m_s) == pytest.approx((2.0, 0.0, 0.0))
    assert turning.theta_rad == pytest.approx(math.pi / 4)
    assert turning.omega_rad_s > 0.0
    second = traj.sample(run_s + spin + 5.0 + RAMP_S * 2)  # cruising up the second segment
    assert (second.x_m, second.y_m, second.theta_rad) == pytest.approx((2.0, 1.0, math.pi / 2))


def test_collinear_waypoints_are_one_run_without_a_stop() -> None:
    traj = waypoints([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], 0.2, limits=LIMITS)
    assert traj.duration_s == pytest.approx(2.0 / 0.2 + 0.2 / 0.5)
    assert traj.sample(5.0 + RAMP_S * 2).v_m_s == 0.2  # passing (1, 0) at cruise


def test_waypoint_headings_stay_continuous_around_a_square() -> None:
    traj = waypoints([(0, 0), (1, 0), (1, 1), (0, 1), (0, 0), (1, 0)], 1.0)
    # Five segments turning left by pi/2 each time: headings 0, pi/2, pi, 3pi/2, 2pi.
    assert traj.sample(traj.duration_s - 0.5).theta_rad == pytest.approx(2 * math.pi)
    assert traj.final_pose == pytest.approx((1.0, 0.0, 2 * math.pi))
    with pytest.raises(TrajectoryError, match=r"^points\[2\]:"):
        waypoints([(0, 0), (1, 0), (1, 0)], 1.0)


def test_a_u_turn_waypoint_turns_half_a_turn_on_the_spot() -> None:
    traj = waypoints([(0.0, 0.0), (1.0, 0.0), (0.0, 0.0)], 0.5, limits=LIMITS)
    assert abs(traj.final_pose[2]) == pytest.approx(math.pi)


def test_hold_keeps_its_pose() -> None:
    held = hold_at((1.0, 2.0, 0.5))
    ref = held.sample(3.0)
    assert (ref.x_m, ref.y_m, ref.theta_rad, ref.v_m_s) == (1.0, 2.0, 0.5, 0.0)
    assert held.duration_s == 0.0
    assert held.progress(0.0) == 1.0
    with pytest.raises(TrajectoryError, match=r"^pose:"):
        hold_at((0.0, math.nan, 0.0))


def _every_kind(limits: MotionLimits, start_speed: float = 0.0) -> dict[str, Trajectory]:
    square = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0)]
    return {
        "line": line((0.0, 0.0), (3.0, 4.0), 0.8, start_speed_m_s=start_speed, limits=limits),
        "short-line": line((0.0, 0.0), (0.05, 0.0), 0.8, start_speed_m_s=start_speed, limits=limits),
        "circle-ccw": circle((0.0, 1.0), 1.0, 0.3, start_speed_m_s=start_speed, limits=limits),
        "circle-cw": circle((0.0, -0.2), 0.2, 0.5, direction="cw", turns=1.5, start_speed_m_s=start_speed,
                            limits=limits),
        "waypoints": waypoints([*square, (3.0, 0.1), (3.0, 0.2)], 0.5, start_speed_m_s=start_speed, limits=limits),
        "stop": decelerate((0.0, 0.0, 0.3), start_speed or 0.4, 0.2, limits),
    }


@pytest.mark.parametrize("start_speed", [0.0, 0.3, 1.2], ids=["from-rest", "moving", "moving-fast"])
@pytest.mark.parametrize("kind", ["line", "short-line", "circle-ccw", "circle-cw", "waypoints", "stop"])
def test_the_sampled_reference_never_exceeds_accel_along_the_path_nor_the_angular_limit(
    kind: str, start_speed: float
) -> None:
    limits = MotionLimits(accel_m_s2=0.5, angular_speed_rad_s=1.5, angular_accel_rad_s2=2.0)
    traj = _every_kind(limits, start_speed)[kind]
    dt = 1e-3
    t = np.arange(0.0, traj.duration_s + 0.2, dt)
    rows = np.array([[r.x_m, r.y_m, r.theta_rad, r.v_m_s, r.omega_rad_s, r.a_m_s2, r.alpha_rad_s2]
                     for r in (traj.sample(float(x)) for x in t)])
    x, y, th, v, omega, a, alpha = rows.T
    tol = 1 + 1e-9
    assert np.all(np.abs(np.diff(v)) <= 0.5 * dt * tol)  # no speed step anywhere, also at the start
    assert np.all(np.abs(a) <= 0.5 * tol)
    assert np.all(np.abs(omega) <= 1.5 * tol)
    assert np.all(np.abs(np.diff(omega)) <= 2.0 * dt * tol)
    assert np.all(np.abs(alpha) <= 2.0 * tol)
    assert v[-1] == 0.0 and omega[-1] == 0.0  # ends at rest
    # Consistent: the pose moves as the reference velocity says (mid-point rule, second order).
    vm, om, thm = 0.5 * (v[1:] + v[:-1]), 0.5 * (omega[1:] + omega[:-1]), 0.5 * (th[1:] + th[:-1])
    assert np.all(np.abs(np.diff(x) - vm * np.cos(thm) * dt) < 1e-5)
    assert np.all(np.abs(np.diff(y) - vm * np.sin(thm) * dt) < 1e-5)
    assert np.all(np.abs(np.diff(th) - om * dt) < 2e-5)


def test_a_trajectory_starts_from_the_robot_speed() -> None:
    traj = line((0.0, 0.0), (5.0, 0.0), 0.2, start_speed_m_s=0.3)
    ref = traj.sample(0.0)
    assert (ref.v_m_s, ref.a_m_s2) == (0.3, -0.5)  # faster than the cruise speed: slows to it


def test_period_mean_acceleration_reaches_the_next_samples_speed() -> None:
    traj = _paper_line()
    t_switch = 0.2  # the ramp ends at v / a = 0.2 s
    ref = traj.sample(t_switch - 0.004, period_s=0.01)  # the phase change falls inside the period
    assert ref.a_m_s2 == pytest.approx((0.1 - traj.sample(t_switch - 0.004).v_m_s) / 0.01)
    assert ref.a_m_s2 == pytest.approx(0.5 * 0.4)
    assert traj.sample(t_switch - 0.004).a_m_s2 == 0.5  # the instantaneous value


def test_stopping_mid_line_decelerates_at_accel_along_the_line_to_rest() -> None:
    traj = _paper_line()
    stop = traj.stopping(50.0, MotionLimits(accel_m_s2=0.25))
    before, after = traj.sample(49.0), stop.sample(49.0)
    assert (after.x_m, after.y_m, after.v_m_s) == (before.x_m, before.y_m, before.v_m_s)  # same time base
    assert stop.duration_s == pytest.approx(50.0 + 0.1 / 0.25)
    here = traj.sample(50.0)
    rest = stop.sample(1e3)
    travelled = math.hypot(rest.x_m - here.x_m, rest.y_m - here.y_m)
    assert travelled == pytest.approx(0.1**2 / (2 * 0.25))  # v^2 / (2 a) = 20 mm further on
    assert math.atan2(rest.y_m - here.y_m, rest.x_m - here.x_m) == pytest.approx(math.pi / 4)
    assert stop.sample(50.2).a_m_s2 == -0.25
    assert stop.kind == "line" and stop.final_pose == (rest.x_m, rest.y_m, rest.theta_rad)


def test_stopping_close_to_the_end_brakes_harder_to_stay_on_the_path() -> None:
    traj = line((0.0, 0.0), (1.0, 0.0), 0.1)  # brakes at 0.5 m/s^2 in its last 10 mm
    t_brake = traj.duration_s - 0.1  # 0.1 m/s -> 0 in 0.2 s: half-way through braking
    stop = traj.stopping(t_brake, MotionLimits(accel_m_s2=0.1))
    assert stop.final_pose[0] == pytest.approx(1.0)  # never past the line's end
    assert stop.duration_s == pytest.approx(traj.duration_s)


def test_stopping_in_a_waypoint_turn_slows_the_spin_and_on_a_circle_stays_on_it() -> None:
    traj = waypoints([(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)], 0.2, limits=LIMITS)
    t_turn = 10.4 + 0.6  # spinning at the first corner
    spinning = traj.sample(t_turn)
    assert spinning.v_m_s == 0.0 and spinning.omega_rad_s > 0.0
    stop = traj.stopping(t_turn, LIMITS)
    rest = stop.sample(1e3)
    assert (rest.x_m, rest.y_m) == pytest.approx((2.0, 0.0))  # still on the spot
    assert spinning.theta_rad < rest.theta_rad <= math.pi / 2 + 1e-12
    ring = circle((0.0, 1.0), 1.0, 0.3, limits=LIMITS)
    rest = ring.stopping(5.0, LIMITS).sample(1e3)
    assert math.hypot(rest.x_m, rest.y_m - 1.0) == pytest.approx(1.0)  # on the circle
    assert wrap_to_pi(rest.theta_rad - (math.atan2(rest.y_m - 1.0, rest.x_m) + math.pi / 2)) == pytest.approx(0.0)


def test_stopping_after_the_end_changes_nothing_and_stopping_twice_is_the_same_stop() -> None:
    traj = _paper_line()
    assert traj.stopping(1e3, LIMITS) is traj
    once = traj.stopping(30.0, LIMITS)
    twice = once.stopping(30.1, LIMITS)
    assert twice.final_pose == pytest.approx(once.final_pose)
    assert twice.duration_s == pytest.approx(once.duration_s)


def test_decelerate_from_teleoperation_keeps_the_arc() -> None:
    stop = decelerate((0.0, 0.0, 0.0), 0.4, 0.4, MotionLimits(accel_m_s2=0.5, angular_accel_rad_s2=10.0))
    assert stop.kind == "stop"
    assert stop.duration_s == pytest.approx(0.4 / 0.5)
    x, y, th = stop.final_pose
    s = 0.4**2 / (2 * 0.5)  # 0.16 m on the arc of radius v / omega = 1 m
    assert th == pytest.approx(s)
    assert (x, y) == pytest.approx((math.sin(s), 1.0 - math.cos(s)))
    spin = decelerate((1.0, 2.0, 0.0), 0.0, -1.0, MotionLimits(angular_accel_rad_s2=2.0))
    assert spin.final_pose == pytest.approx((1.0, 2.0, -0.25))  # omega^2 / (2 alpha), on the spot
    assert decelerate((1.0, 2.0, 3.0), 0.0, 0.0).duration_s == 0.0
    with pytest.raises(TrajectoryError):
        decelerate((0.0, 0.0, 0.0), math.nan, 0.0)


def test_motion_limits_must_be_positive() -> None:
    with pytest.raises(TrajectoryError, match=r"^accel_m_s2:"):
        MotionLimits(accel_m_s2=0.0)


def test_the_core_is_geometry_only_and_imports_no_wire_schema_library() -> None:
    import ast
    from pathlib import Path

    core = Path(__file__).resolve().parents[2] / "wmr_drive" / "core"
    for path in sorted(core.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert "msgspec" not in names, path
