"""The estimator (core/localization/estimator.py) on a synthetic robot: convergence, replay, gate, guard,
lost mode, bounds, parked freeze, the l_a turn rule and the lever arm. Pure and seeded."""

from __future__ import annotations

import copy
import math

import pytest

from tests.unit.synthetic_drive import LA_M, WORN_RIGHT, Drive, figure8, params, run, straight
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import Estimator, Localizer, PoseFix
from wmr_drive.core.localization.ekf import CL, CR, LA


def _fresh(**overrides: object) -> Estimator:
    return Estimator(params(**overrides), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_worn_right_wheel_is_learnt_on_a_straight_line_and_l_a_is_left_alone(seed: int) -> None:
    est, drive = _fresh(), Drive(seed=seed)
    outcomes = run(est, drive, 60.0)
    assert outcomes[:3] == ["acquiring", "acquiring", "initialized"]  # three agreeing fixes give the first pose
    assert abs(est.x[CR] / WORN_RIGHT - 1.0) < 0.006
    assert abs(est.x[CL] - 1.0) < 0.006
    for i, truth in ((CR, WORN_RIGHT), (CL, 1.0)):  # consistent: the error is within 3.5 sigma
        assert abs(est.x[i] - truth) < 3.5 * est.sigma(i)
    # A straight line teaches nothing about l_a: the turn rule keeps it (only the start, before the
    # filter knows C_r, looks like turning to the encoders: it must stay well within its prior sigma).
    assert abs(est.x[LA] - LA_M) < 0.25 * 0.05 * LA_M
    assert 0.6 < est.nis_per_dof_recent < 1.6
    assert est.mode(drive.t_s) == "fused"
    assert math.hypot(est.x[0] - drive.x_m, est.x[1] - drive.y_m) < 0.02


def test_track_width_is_learnt_on_a_figure_8() -> None:
    est, drive = _fresh(), Drive(c_r=1.0, la_m=LA_M * 1.03, seed=5)
    run(est, drive, 2 * 62.83 + 5.0, figure8)
    assert abs(est.x[LA] / (LA_M * 1.03) - 1.0) < 0.01
    assert abs(est.x[CR] - 1.0) < 0.005 and abs(est.x[CL] - 1.0) < 0.005


def test_a_fix_applied_150_ms_late_gives_the_state_a_timely_one_gives() -> None:
    timely, late = _fresh(), _fresh()
    drive = Drive(seed=3)
    for est in (timely, late):
        est.predict(0.0, 0.0, 0.0)
    in_flight: list[tuple[int, PoseFix]] = []
    for k in range(3000):  # 30 s of a figure-8's first loop
        u = drive.step(*figure8(drive.t_s))
        timely.predict(drive.t_s, *u)
        late.predict(drive.t_s, *u)
        if k % 20 == 19:
            fix = drive.fix()
            timely.apply_fix(fix)
            in_flight.append((k + 15, fix))
        while in_flight and in_flight[0][0] <= k:
            late.apply_fix(in_flight.pop(0)[1])
    for _, fix in in_flight:  # still within history_s: applied at their capture time too
        late.apply_fix(fix)
    assert late.counters == timely.counters and late.counters["accepted"] == 147  # the first three initialise
    assert late.x == pytest.approx(timely.x, rel=1e-12, abs=1e-12)
    for row_t, row_l in zip(timely.p, late.p, strict=True):
        assert row_l == pytest.approx(row_t, rel=1e-9, abs=1e-18)


def test_out_of_order_fixes_give_the_state_in_order_fixes_give() -> None:
    # No guard (its "two in a row" depends on order); everything else is order-independent.
    in_order, shuffled = _fresh(guard_off_after_init_s=1e9), _fresh(guard_off_after_init_s=1e9)
    drive_a, drive_b = Drive(seed=4), Drive(seed=4)
    run(in_order, drive_a, 10.0, figure8, latency_s=0.1)
    run(shuffled, drive_b, 10.0, figure8, latency_s=0.1)
    fixes_a: list[PoseFix] = []
    fixes_b: list[PoseFix] = []
    for k in range(40):
        u = drive_a.step(0.1, 0.1)
        drive_b.step(0.1, 0.1)
        in_order.predict(drive_a.t_s, *u)
        shuffled.predict(drive_b.t_s, *u)
        if k % 10 == 9:
            fixes_a.append(drive_a.fix())
            fixes_b.append(drive_b.fix())
    assert fixes_a == fixes_b
    for fix in fixes_a:
        assert in_order.apply_fix(fix) == "accepted"
    for fix in reversed(fixes_b):  # newest first, each older one replayed before the newer ones
        assert shuffled.apply_fix(fix) == "accepted"
    assert shuffled.x == pytest.approx(in_order.x, abs=1e-9)
    for row_a, row_b in zip(in_order.p, shuffled.p, strict=True):
        assert row_b == pytest.approx(row_a, rel=1e-7, abs=1e-15)


def test_an_outlier_is_rejected_and_changes_nothing() -> None:
    est, drive = _fresh(), Drive(seed=6)
    run(est, drive, 10.0)
    x, p = list(est.x), copy.deepcopy(est.p)
    history = [(t.x, t.p) for t in est.history.ticks]
    assert est.apply_fix(drive.fix(offset_m=(0.5, 0.0))) == "rejected"
    assert (est.x, est.p) == (x, p)
    assert [(t.x, t.p) for t in est.history.ticks] == history
    assert est.counters["rejected"] == 1


def test_stale_and_future_fixes_are_counted_not_applied() -> None:
    est, drive = _fresh(), Drive(seed=7)
    run(est, drive, 5.0)
    x = list(est.x)
    old = drive.fix()
    stale = PoseFix(old.x_m, old.y_m, None, drive.t_s - 1.5, 0.01, None)
    future = PoseFix(old.x_m, old.y_m, None, drive.t_s + 0.5, 0.01, None)
    nan = PoseFix(math.nan, old.y_m, None, drive.t_s, 0.01, None)
    assert [est.apply_fix(f) for f in (stale, future, nan)] == ["too_old", "out_of_range", "out_of_range"]
    assert est.x == x
    assert (est.counters["too_old"], est.counters["out_of_range"]) == (1, 2)


def test_ten_rejections_in_a_row_are_lost_and_consistent_fixes_reacquire_while_parked() -> None:
    est, drive = _fresh(probe_distance_m=0.0), Drive(seed=8)  # no heading probe: the filter's heading kept
    run(est, drive, 20.0)
    sig_before = [est.sigma(i) for i in (CR, CL, LA)]
    outcomes = run(est, drive, 0.2 * 12, lambda t: (0.0, 0.0), fix_every=20, latency_s=0.0,
                   fix=lambda d: d.fix(offset_m=(1.0, 0.0)))  # the robot was "moved" by 1 m, parked
    assert outcomes[:10] == ["rejected"] * 10
    assert est.lost and est.mode(drive.t_s) == "lost"
    assert outcomes[10:12] == ["reacquiring", "reacquiring"]
    more = run(est, drive, 0.2, lambda t: (0.0, 0.0), fix_every=20, latency_s=0.0,
               fix=lambda d: d.fix(offset_m=(1.0, 0.0)))
    assert more == ["reacquired"]
    assert not est.lost and est.mode(drive.t_s) == "fused"
    assert est.x[0] == pytest.approx(drive.x_m + 1.0, abs=0.02)
    for i, before in zip((CR, CL, LA), sig_before, strict=True):  # parameters kept, sigma x2 (covariance x4)
        assert est.sigma(i) == pytest.approx(2.0 * before, rel=0.05)


def test_parameters_stay_in_their_bounds_and_clamps_are_counted() -> None:
    est = _fresh(guard_off_after_init_s=1e9)
    drive = Drive(c_r=0.45, seed=9)  # a wheel far worse than the bounds allow (0.6)
    run(est, drive, 30.0)
    assert est.counters["clamped"] > 0
    assert est.x[CR] >= 0.6
    assert min(t.x[CR] for t in est.history.ticks) >= 0.6


def test_no_parameter_moves_while_parked() -> None:
    est, drive = _fresh(), Drive(seed=10)
    run(est, drive, 15.0)
    run(est, drive, 0.5, lambda t: (0.0, 0.0))  # the first fix after the stop still saw the last metres
    params_before = est.x[3:]
    outcomes = run(est, drive, 10.0, lambda t: (0.0, 0.0))
    assert outcomes and set(outcomes) == {"accepted"}
    assert est.x[3:] == params_before


def test_a_large_innovation_freezes_the_parameters_for_the_guard_hold() -> None:
    est, drive = _fresh(), Drive(seed=11)
    run(est, drive, 25.0)  # past guard_off_after_init_s (20 s)
    p = est.p
    # A fix off by about 3.4 sigma of its innovation: above the 99 % guard, below the 99.9 % gate.
    sigma_inn = math.sqrt(p[1][1] + 0.01 ** 2)
    assert est.apply_fix(PoseFix(drive.x_m, drive.y_m + 3.4 * sigma_inn, None, drive.t_s, 0.01, None)) == "accepted"
    assert est.counters["guard_holds"] == 1
    frozen = est.x[3:]
    run(est, drive, 2.5)  # fixes keep coming: parameters frozen
    assert est.x[3:] == frozen
    run(est, drive, 2.0)  # hold over (3 s): they move again
    assert est.x[CR] != frozen[0]


def test_a_fix_point_ahead_of_the_axle_is_handled_by_the_lever_arm() -> None:
    lever = (0.15, 0.05)
    est, drive = _fresh(lever_arm_m=lever), Drive(seed=12)
    run(est, drive, 60.0, figure8, fix=lambda d: d.fix(lever_arm_m=lever))
    assert abs(est.x[CR] / WORN_RIGHT - 1.0) < 0.01
    assert math.hypot(est.x[0] - drive.x_m, est.x[1] - drive.y_m) < 0.02  # the axle, not the marker


def test_heading_fixes_are_fused_with_three_degrees_of_freedom() -> None:
    est, drive = _fresh(), Drive(seed=13)
    run(est, drive, 30.0, straight, fix=lambda d: d.fix(std_theta_rad=0.01))
    assert abs(est.x[CR] / WORN_RIGHT - 1.0) < 0.006
    assert abs(est.x[2] - drive.theta_rad) < 0.02
    assert est.counters["accepted"] > 100


def test_set_pose_forgets_the_fixes_and_the_next_fix_initialises_again() -> None:
    est, drive = _fresh(), Drive(seed=14)
    run(est, drive, 5.0)
    est.set_pose(0.0, 0.0, 0.0)
    assert not est.initialized and est.last_fix_t_s is None
    assert run(est, drive, 0.8)[:3] == ["acquiring", "acquiring", "initialized"]
    assert est.x[0] == pytest.approx(drive.x_m, abs=0.05)


def test_a_numerically_broken_fix_is_dropped_and_counted_never_raised_into_the_loop() -> None:
    loc = Localizer(params(initial_fixes=1), DiffDriveGeometry(0.11, LA_M), (0.0, 0.0, 0.0))
    drive = Drive(seed=15)
    angles = [0.0, 0.0]
    for k in range(30):
        u_r, u_l = drive.step(0.1, 0.0)
        angles = [angles[0] + u_r / 0.11, angles[1] + u_l / 0.11]
        loc.on_wheels(drive.t_s, *angles)
        loc.step(drive.t_s, 0.01, (drive.fix(),) if k in (10, 28) else (), (0.0, 0.0, 0.0))
        if k == 20:
            for tick in loc.estimator.history.ticks:  # a corrupted covariance
                tick.p[0][0] = -1.0
    assert loc.status.failed == 1 and loc.status.accepted == 0
