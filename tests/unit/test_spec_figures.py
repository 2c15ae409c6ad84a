"""The figures of docs/controllers.md §8, reproduced through the pure core and the simulated plant.

Ideal actuators and exact encoders unless said, dt = 0.01 s, the paper line (0, 0) -> (10, 10)
at 0.1 m/s, robot R = 0.11 m, l_a = 0.32 m, start (0, 0, 0). "Steady" = the last 20 % of the
run. Errors are the controller's view (odometry pose against the reference) unless they are
explicitly ground truth. No limiter unless said (limits generous enough never to bind).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bus.plant import WheelParams
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.limits import Limiter

try:  # tests/unit is not a package today; keep working if it becomes one
    from closed_loop import PAPER_LINE_DURATION_S, TRACK_HALF_WIDTH_M, run
except ImportError:  # pragma: no cover
    from tests.unit.closed_loop import PAPER_LINE_DURATION_S, TRACK_HALF_WIDTH_M, run

V_R = 0.1  # m/s, the paper's speed
CIRCLE_D2_CCW = {"kind": "circle", "radius": 2.0, "speed": V_R, "direction": "ccw", "turns": 1}
ALIGNED = (0.0, 0.0, math.pi / 4)
ALL = ["conventional", "position_orientation", "proposed", "kanayama"]
# The paper's proposed law (docs/controllers.md §6C as printed): no cross-track term, no feed-forward.
PAPER_C: dict[str, object] = {"gains": {"Kn": 0.0}, "feedforward": False}


@pytest.mark.parametrize("controller", ["kanayama", "position_orientation"])
@pytest.mark.parametrize(
    "wheel",
    [WheelParams(), WheelParams(encoder_counts_per_rev=4096, motor_time_constant_s=0.05)],
    ids=["exact", "4096cpr-50ms-lag"],
)
def test_odometry_stays_within_2_mm_of_the_truth_over_the_14_m_run(controller: str, wheel: WheelParams) -> None:
    # 5 s beyond the trajectory so the robot is at rest when compared (the trapezoid lags half a
    # period while moving, 0.5 mm at 0.1 m/s; that is inside the bound during the run too).
    r = run(controller, duration_s=PAPER_LINE_DURATION_S + 5.0, right_wheel=wheel, left_wheel=wheel)
    assert math.hypot(*(r.truth[-1, :2] - r.ref[-1, :2])) < 0.05  # it did drive the 14.1 m
    distance = r.odom_truth_distance_m()
    assert distance[-1] < 2e-3
    assert distance.max() < 2e-3


def test_position_orientation_lags_v_r_over_kp_along_the_line() -> None:
    r = run("position_orientation")
    lag = r.cruise_tail(r.along_m)
    expected = V_R / 20.0  # v = Kp e_t = v_r in steady state: e_t = 0.1 / 20 = 5.0 mm
    assert np.all(np.abs(lag - expected) < 0.03 * expected)


def test_position_orientation_lags_omega_r_over_ko_in_heading_on_a_circle() -> None:
    r = run("position_orientation", CIRCLE_D2_CCW)
    lag = r.cruise_tail(r.heading_rad)
    expected = (V_R / 2.0) / 14.0  # omega_r = v / D = 0.05 rad/s; Ko e_th = omega_r: 3.571 mrad
    assert np.all(np.abs(lag - expected) < 0.05 * expected)


def test_proposed_started_aligned_lags_v_r_over_kp_with_no_cross_track_error() -> None:
    r = run("proposed", start_pose=ALIGNED, **PAPER_C)  # type: ignore[arg-type]
    lag = r.cruise_tail(r.along_m)
    expected = V_R / 4.0  # eq. 23 steady: K1 w = u - CVW3 with E -> 0: e_t = K1 v_r / Kp = 25 mm
    assert np.all(np.abs(lag - expected) < 0.03 * expected)
    assert np.all(np.abs(r.tail(r.cross_m)) < 1e-3)


def test_kanayama_tracks_the_line_within_1_mm() -> None:
    r = run("kanayama")
    assert np.all(np.abs(r.tail(r.along_m)) < 1e-3)
    assert np.all(np.abs(r.tail(r.cross_m)) < 1e-3)


def test_kanayama_recovers_from_a_half_metre_lateral_offset_within_5_s() -> None:
    # Start on the line's normal, 0.5 m to the right of the reference, heading along the line.
    start = (0.5 * math.sin(math.pi / 4), -0.5 * math.cos(math.pi / 4), math.pi / 4)
    r = run("kanayama", start_pose=start, duration_s=15.0)
    assert r.cross_m[0] == pytest.approx(0.5)
    after = r.t_s >= 5.0
    # "Recovered": from 5 s on, within 1 % of the offset (5 mm) across and 0.05 rad in heading.
    assert np.all(np.abs(r.cross_m[after]) < 5e-3)
    assert np.all(np.abs(r.heading_rad[after]) < 0.05)
    assert np.all(np.abs(r.along_m[after]) < 5e-3)


@pytest.mark.parametrize("controller", ALL)
def test_every_controller_with_feedforward_has_no_steady_along_track_lag(controller: str) -> None:
    r = run(controller, feedforward=True)
    assert np.all(np.abs(r.tail(r.along_m)) < 1e-3)


def test_worn_right_wheel_uncalibrated_drives_metres_off_while_odometry_sees_millimetres() -> None:
    r = run("kanayama", right_wheel=WheelParams(radius_m=0.09))
    along, cross = r.truth_errors()
    assert math.hypot(along[-1], cross[-1]) > 1.0  # ground truth: metres off the line
    # The truth turns at (0.09 - 0.11) * 0.909 / 0.64 = -0.0284 rad/s while odometry says 0:
    assert r.truth[-1, 2] < math.pi / 4 - 3.0  # ~4 rad of unseen clockwise turn in 141 s
    assert np.all(np.abs(r.tail(r.along_m)) < 1e-3)  # odometry's view: millimetres
    assert np.all(np.abs(r.tail(r.cross_m)) < 1e-3)


def test_worn_right_wheel_calibrated_keeps_the_truth_within_1_cm_of_odometry() -> None:
    r = run("kanayama", right_wheel=WheelParams(radius_m=0.09), right_radius_multiplier=0.09 / 0.11)
    assert r.odom_truth_distance_m().max() < 0.01


def test_worn_right_wheel_with_c1_rounded_to_0_818_drifts_as_the_radius_error_predicts() -> None:
    # docs/controllers.md §8: C1 rounded to 0.818 does not keep the truth within 1 cm over 14.1 m: the residual
    # relative radius error eps = 1 - 0.818 * 0.11 / 0.09 = 2.22e-4 turns the truth by
    # eps * s / (2 l_a) unseen, a lateral drift of eps * s^2 / (4 l_a) = 34.7 mm at s = 14.14 m.
    r = run("kanayama", right_wheel=WheelParams(radius_m=0.09), right_radius_multiplier=0.818)
    eps = 1.0 - 0.818 * 0.11 / 0.09
    predicted = eps * (10.0 * math.sqrt(2)) ** 2 / (4 * TRACK_HALF_WIDTH_M)
    assert r.odom_truth_distance_m()[-1] == pytest.approx(predicted, rel=0.1)


def test_literal_compensator_fails_on_the_diagonal_from_heading_zero() -> None:
    # E_ref = 0 drags the heading back to theta_0 = 0 against Ko e_th: the robot drives along x
    # while the reference goes up the diagonal (observed: e_th -> pi/4, ~9 m across at the end).
    r = run("proposed", compensator="literal", **PAPER_C)  # type: ignore[arg-type]
    assert np.all(np.abs(r.tail(r.heading_rad) - math.pi / 4) < 0.05)
    assert abs(r.cross_m[-1]) > 5.0
    # The same start with the reference compensator turns onto the line's heading.
    ok = run("proposed", compensator="reference", **PAPER_C)  # type: ignore[arg-type]
    assert np.all(np.abs(ok.tail(ok.heading_rad)) < 1e-3)
    assert np.all(np.abs(ok.cruise_tail(ok.along_m) - V_R / 4.0) < 0.03 * V_R / 4.0)


def test_literal_compensator_started_aligned_behaves_like_the_paper() -> None:
    r = run("proposed", compensator="literal", start_pose=ALIGNED, **PAPER_C)  # type: ignore[arg-type]
    assert np.all(np.abs(r.cruise_tail(r.along_m) - V_R / 4.0) < 0.03 * V_R / 4.0)
    assert np.all(np.abs(r.tail(r.cross_m)) < 1e-3)


@pytest.mark.parametrize("controller", ALL)
def test_default_config_limits_respected_in_closed_loop(controller: str) -> None:
    geo = DiffDriveGeometry(0.11, TRACK_HALF_WIDTH_M)
    limiter = Limiter(geo, wheel_speed_rad_s=20.0, wheel_accel_rad_s2=100.0, linear_speed_m_s=1.5,
                      angular_speed_rad_s=6.0)  # fmt: skip
    r = run(controller, limiter=limiter)
    assert np.all(np.abs(r.cmd) <= 20.0 + 1e-9)
    assert np.all(np.abs(np.diff(r.cmd, axis=0)) <= 100.0 * 0.01 + 1e-9)
    assert np.all(np.abs(r.tail(r.heading_rad)) < 1e-3)  # still converged onto the line's heading


def test_proposed_with_tight_wheel_limits_still_settles_thanks_to_anti_windup() -> None:
    geo = DiffDriveGeometry(0.11, TRACK_HALF_WIDTH_M)
    limiter = Limiter(geo, wheel_speed_rad_s=3.0, wheel_accel_rad_s2=20.0, linear_speed_m_s=1.5,
                      angular_speed_rad_s=6.0)  # fmt: skip
    r = run("proposed", limiter=limiter, **PAPER_C)  # type: ignore[arg-type]
    assert np.abs(r.cmd).max() == pytest.approx(3.0)  # the limit did bind during the turn
    assert np.all(np.abs(r.cruise_tail(r.along_m) - V_R / 4.0) < 0.03 * V_R / 4.0)
    assert np.all(np.abs(r.tail(r.heading_rad)) < 1e-3)
