"""The straight-run pre-step and UMBmark formulas against an exact kinematic robot (no controller, no noise).

The model robot drives exactly what its believed odometry commands: a leg is equal *believed*
rim travel, a turn is a believed +-pi/2 on the spot; the true rim travel of each wheel is the
believed one times C_true / C_believed, and the body follows the exact arcs with the true track.
"""

from __future__ import annotations

import math

import pytest

from wmr_drive.tools.calibrate.umbmark_formulas import (
    Odometry,
    return_error,
    square_points,
    straight_correction,
    umbmark_correction,
)

NOMINAL = Odometry(1.0, 1.0, 0.32)


def _move(pose: tuple[float, float, float], d_r: float, d_l: float, l_a: float) -> tuple[float, float, float]:
    x, y, th = pose
    s, dth = 0.5 * (d_r + d_l), (d_r - d_l) / (2.0 * l_a)
    half = 0.5 * dth
    chord = s if abs(half) < 1e-12 else s * math.sin(half) / half
    return (x + chord * math.cos(th + half), y + chord * math.sin(th + half), th + dth)


def _true_rims(believed: Odometry, truth: Odometry, b_r: float, b_l: float) -> tuple[float, float]:
    return (b_r * truth.right_radius_multiplier / believed.right_radius_multiplier,
            b_l * truth.left_radius_multiplier / believed.left_radius_multiplier)


def straight_end(believed: Odometry, truth: Odometry, distance_m: float) -> tuple[float, float]:
    d_r, d_l = _true_rims(believed, truth, distance_m, distance_m)
    x, y, _ = _move((0.0, 0.0, 0.0), d_r, d_l, truth.track_half_width_m)
    return (x, y)


def square_end(believed: Odometry, truth: Odometry, side_m: float, direction: str) -> tuple[float, float]:
    sign = 1.0 if direction == "ccw" else -1.0
    pose = (0.0, 0.0, 0.0)
    for _ in range(4):
        pose = _move(pose, *_true_rims(believed, truth, side_m, side_m), truth.track_half_width_m)
        turn = sign * believed.track_half_width_m * 0.5 * math.pi  # believed rim travel of the turn
        pose = _move(pose, *_true_rims(believed, truth, turn, -turn), truth.track_half_width_m)
    return (pose[0], pose[1])


def _umbmark_pass(believed: Odometry, truth: Odometry, side_m: float) -> Odometry:
    cw = [return_error(square_end(believed, truth, side_m, "cw"), (0.0, 0.0))]
    ccw = [return_error(square_end(believed, truth, side_m, "ccw"), (0.0, 0.0))]
    return umbmark_correction(cw, ccw, side_m, believed).corrected


def test_the_straight_run_formula_is_exact_for_an_arc() -> None:
    truth = Odometry(0.09 / 0.11, 1.0, 0.32)  # the paper's worn right wheel: an 18 % error
    result = straight_correction([straight_end(NOMINAL, truth, 2.0)], 2.0, NOMINAL)
    assert result.corrected.right_radius_multiplier == pytest.approx(truth.right_radius_multiplier, rel=1e-12)
    assert result.corrected.left_radius_multiplier == pytest.approx(1.0, rel=1e-12)
    assert result.heading_change_rad < 0.0  # the smaller right wheel curves the robot clockwise


@pytest.mark.parametrize("error", [0.01, 0.001])
def test_small_errors_give_the_predicted_alpha_and_beta(error: float) -> None:
    # Right wheel large: legs curve CCW (beta > 0). True track wide: under-turning (alpha > 0).
    truth = Odometry(1.0 + error, 1.0, 0.32 * (1.0 + error))
    cw = [square_end(NOMINAL, truth, 2.0, "cw")]
    ccw = [square_end(NOMINAL, truth, 2.0, "ccw")]
    result = umbmark_correction(cw, ccw, 2.0, NOMINAL)
    # First order: beta = the heading change of a leg, (d_r - d_l) / (2 l_a) = L error / (2 l_a);
    # alpha = (pi/2) (1 - E_s / E_b) with E_s = 1 + error / 2 the mean wheel scale, E_b = 1 + error.
    assert result.beta_rad == pytest.approx(2.0 * error / (2.0 * truth.track_half_width_m), rel=10 * error)
    under_turn = 0.5 * math.pi * (1.0 - (1.0 + 0.5 * error) / (1.0 + error))
    assert result.alpha_rad == pytest.approx(under_turn, rel=30 * error)
    # The x- and y-based estimates differ only by second-order terms.
    assert abs(result.alpha_xy_rad[0] - result.alpha_xy_rad[1]) < 60 * error**2
    assert abs(result.beta_xy_rad[0] - result.beta_xy_rad[1]) < 60 * error**2
    # One pass corrects the errors to second order. UMBmark knows no scale: the reference is the
    # truth at the believed mean wheel scale (C_r + C_l = 2).
    scale = 1.0 + 0.5 * error
    off = result.corrected.relative_to(Odometry((1.0 + error) / scale, 1.0 / scale, truth.track_half_width_m / scale))
    assert max(abs(e) for e in off) < 5.0 * error**2


def test_umbmark_alone_is_blind_to_a_common_scale() -> None:
    truth = Odometry(1.05, 1.05, 0.32 * 1.05)  # everything 5 % larger: squares close perfectly
    cw, ccw = [square_end(NOMINAL, truth, 2.0, "cw")], [square_end(NOMINAL, truth, 2.0, "ccw")]
    result = umbmark_correction(cw, ccw, 2.0, NOMINAL)
    assert result.e_max_m == pytest.approx(0.0, abs=1e-9)
    assert result.corrected.relative_to(NOMINAL) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("truth", [
    Odometry(0.09 / 0.11, 1.0, 0.32),  # worn right
    Odometry(1.0, 0.09 / 0.11, 0.32),  # worn left
    Odometry(1.0, 1.0, 0.32 * 1.03),  # track +3 %
    Odometry(0.09 / 0.11, 1.0, 0.32 * 1.03),  # both
])
def test_straight_pass_then_umbmark_passes_converge_to_the_truth(truth: Odometry) -> None:
    believed = NOMINAL
    for _ in range(2):
        believed = straight_correction([straight_end(believed, truth, 2.0)], 2.0, believed).corrected
        believed = _umbmark_pass(believed, truth, 2.0)
    assert max(abs(e) for e in believed.relative_to(truth)) < 1e-3


def test_square_corners_and_e_max() -> None:
    assert square_points(2.0, "cw") == [(0, 0), (2, 0), (2, -2), (0, -2), (0, 0)]
    assert square_points(2.0, "ccw") == [(0, 0), (2, 0), (2, 2), (0, 2), (0, 0)]
    result = umbmark_correction([(0.03, -0.04)], [(0.0, 0.01)], 2.0, NOMINAL)
    assert result.e_max_m == pytest.approx(0.05)
    with pytest.raises(ValueError, match="no measurements"):
        umbmark_correction([], [(0.0, 0.0)], 2.0, NOMINAL)
