"""A calibration loaded from the state file reaches the kinematics and the controller from the start."""

from __future__ import annotations

import pytest

from tests.unit.synthetic_drive import LA_M, R_M, WORN_RIGHT, params
from wmr_drive.core.kinematics import DiffDriveGeometry
from wmr_drive.core.localization import Localizer, Prior
from wmr_drive.runtime.calibration_store import CalibrationRecord, prior_from_record

CONFIGURED = DiffDriveGeometry(R_M, LA_M)


def _record(sigma: float) -> CalibrationRecord:
    return CalibrationRecord(robot_id="r", wheel_radius_m=R_M, right_radius_multiplier=WORN_RIGHT,
                             right_radius_multiplier_sigma=sigma, left_radius_multiplier=1.0,
                             left_radius_multiplier_sigma=sigma, track_half_width_m=LA_M * 1.01,
                             track_half_width_sigma_m=LA_M * sigma, distance_m=1.0, distance_since_fix_m=0.0,
                             accepted_fixes=10, saved_unix_s=1.0, last_fix_unix_s=1.0)


@pytest.mark.parametrize(("sigma", "multipliers", "track"), [(0.002, True, True), (0.01, False, True),
                                                              (0.03, False, False)])
def test_a_group_is_applied_from_the_start_when_its_saved_sigmas_are_below_the_thresholds(
        sigma: float, multipliers: bool, track: bool) -> None:
    prior = prior_from_record(_record(sigma), R_M, LA_M, 2.0, 0.01, (0.005, 0.02))
    assert (prior.apply_multipliers, prior.apply_track) == (multipliers, track)
    # The inflated sigmas are what the filter starts from either way.
    assert prior.right_radius_multiplier_sigma == pytest.approx(max(2 * sigma, 0.01))


def test_without_apply_flags_nothing_changes_until_a_fix() -> None:
    loc = Localizer(params(), CONFIGURED, (0.0, 0.0, 0.0))
    assert loc.geometry == CONFIGURED and not loc.controls
    assert loc.step(0.01, 0.01, [], (0.5, 0.0, 0.0)) is False
    assert loc.pose((0.5, 0.0, 0.0)) == (0.5, 0.0, 0.0)  # the raw odometry


def test_an_applied_calibration_reaches_the_kinematics_once_and_the_controller_dead_reckons_with_it() -> None:
    prior = Prior(WORN_RIGHT, 1.0, LA_M * 1.01, 0.01, 0.01, 0.005, apply_multipliers=True, apply_track=True)
    loc = Localizer(params(prior=prior), CONFIGURED, (0.0, 0.0, 0.0))
    assert loc.geometry == DiffDriveGeometry(R_M, LA_M * 1.01, WORN_RIGHT, 1.0)
    assert loc.controls and loc.status.source == "fused"
    loc.on_wheels(0.0, 0.0, 0.0)
    assert loc.step(0.0, 0.01, [], (0.0, 0.0, 0.0)) is True  # handed to the kinematics at the first step
    assert loc.step(0.01, 0.01, [], (0.0, 0.0, 0.0)) is False  # and only then
    # One metre on each wheel's nominal rim: the worn right wheel rolled 0.818 m, so the estimator
    # turns right and goes less far than the raw odometry (which the controller no longer sees).
    turn = 1.0 / R_M
    loc.on_wheels(0.02, turn, turn)
    x_m, _, theta_rad = loc.pose((1.0, 0.0, 0.0))
    assert theta_rad == pytest.approx((WORN_RIGHT - 1.0) / (2 * LA_M * 1.01), rel=1e-6)
    assert x_m == pytest.approx((WORN_RIGHT + 1.0) / 2, rel=0.02) and x_m < 0.91
    loc.set_pose(2.0, 3.0, 0.5)
    assert loc.controls and loc.pose((0.0, 0.0, 0.0)) == pytest.approx((2.0, 3.0, 0.5))
