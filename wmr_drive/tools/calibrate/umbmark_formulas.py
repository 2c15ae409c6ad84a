"""Offline odometry calibration without fixes: the straight-run pre-step and Borenstein's UMBmark.

Pure formulas (docs/calibration.md §3.2; Borenstein & Feng 1996). Convention of the daemon:
wheel 1 = right, theta CCW-positive; C_r, C_l multiply the nominal radius R, l_a is the half
track. Every run starts at the same mark with heading +x; positions are in that start frame [m].

Step 0, straight runs: the robot drives D [m] straight *on its odometry* (equal believed rim
travel), so truly it drives an arc; from the true end point's chord c = hypot(x_e, y_e) and
direction gamma = atan2(y_e, x_e):

    beta = 2 gamma (true heading change),  s = c (beta / 2) / sin(beta / 2) (true arc length)
    E_r = (s + l_a beta) / D,  E_l = (s - l_a beta) / D,   C_r <- E_r C_r,  C_l <- E_l C_l

exact for an arc of any size. It fixes the common scale, which UMBmark cannot see.

Step 1, UMBmark: n runs of a square of side L clockwise (legs +x, -y, -x, +y: right turns) and
n counter-clockwise, on odometry, with turns on the spot; after each the return error
eps = true end - odometry end. With the per-direction means (x_cw, y_cw), (x_ccw, y_ccw):

    alpha = (x_cw + x_ccw) / (-4 L)  and  (y_cw - y_ccw) / (-4 L)      (turn error; > 0: under-turning)
    beta  = (x_cw - x_ccw) / (-4 L)  and  (y_cw + y_ccw) / (-4 L)      (leg curvature; > 0: legs curve CCW)
    E_b = (pi / 2) / (pi / 2 - alpha),  R_c = (L / 2) / sin(beta / 2)
    E_d = (R_c + E_b l_a) / (R_c - E_b l_a)          (true r_r / r_l over believed)
    l_a <- E_b l_a,  C_r <- C_r 2 E_d / (1 + E_d),  C_l <- C_l 2 / (1 + E_d)

The x- and y-based values are averaged; their disagreement says the errors are too large for
the linearisation (do step 0 first). Borenstein's E_max = max(|mean eps_cw|, |mean eps_ccw|).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, replace

Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Odometry:
    """What is calibrated: C_r, C_l (effective radius / nominal R) and the half track l_a [m]."""

    right_radius_multiplier: float
    left_radius_multiplier: float
    track_half_width_m: float

    def relative_to(self, other: Odometry) -> tuple[float, float, float]:
        """(C_r, C_l, l_a) as fractions off `other`: self / other - 1."""
        return (self.right_radius_multiplier / other.right_radius_multiplier - 1.0,
                self.left_radius_multiplier / other.left_radius_multiplier - 1.0,
                self.track_half_width_m / other.track_half_width_m - 1.0)


@dataclass(frozen=True, slots=True)
class StraightResult:
    """One straight pass: the mean true end, the true heading change beta [rad], E_r, E_l."""

    end: Point
    heading_change_rad: float
    right_scale: float
    left_scale: float
    corrected: Odometry


@dataclass(frozen=True, slots=True)
class UmbmarkResult:
    """One UMBmark pass: mean return errors, alpha and beta [rad] (x- and y-based), E_max [m]."""

    mean_cw: Point
    mean_ccw: Point
    alpha_rad: float
    beta_rad: float
    alpha_xy_rad: tuple[float, float]
    beta_xy_rad: tuple[float, float]
    e_max_m: float
    track_scale: float  # E_b
    diameter_ratio: float  # E_d
    corrected: Odometry
    # 1-sigma of alpha and beta from the run-to-run scatter (nan with one run per direction):
    # corrections below about twice these are noise, not systematic error.
    alpha_sigma_rad: float = math.nan
    beta_sigma_rad: float = math.nan


def _mean(points: Sequence[Point]) -> Point:
    if not points:
        raise ValueError("no measurements")
    return (statistics.fmean(p[0] for p in points), statistics.fmean(p[1] for p in points))


def straight_correction(ends: Sequence[Point], distance_m: float, odometry: Odometry, *,
                        keep_turn: bool = False) -> StraightResult:
    """Step 0 from the true end points of runs that drove distance_m [m] straight on `odometry`.

    keep_turn: scale l_a with the mean of C_r, C_l, keeping (C_r + C_l) / l_a (what a turn on the
    spot depends on) as it was: once UMBmark has calibrated the turns, a new scale must not undo them.
    """
    if not (math.isfinite(distance_m) and distance_m > 0.0):
        raise ValueError(f"distance_m: expected > 0, got {distance_m!r}")
    x_e, y_e = _mean(ends)
    chord = math.hypot(x_e, y_e)
    gamma = math.atan2(y_e, x_e)
    beta = 2.0 * gamma
    half = 0.5 * beta
    arc = chord if abs(half) < 1e-12 else chord * half / math.sin(half)
    l_a = odometry.track_half_width_m
    e_r = (arc + l_a * beta) / distance_m
    e_l = (arc - l_a * beta) / distance_m
    c_r, c_l = e_r * odometry.right_radius_multiplier, e_l * odometry.left_radius_multiplier
    l_a_new = l_a * (c_r + c_l) / (odometry.right_radius_multiplier + odometry.left_radius_multiplier) if keep_turn \
        else l_a
    corrected = replace(odometry, right_radius_multiplier=c_r, left_radius_multiplier=c_l, track_half_width_m=l_a_new)
    return StraightResult((x_e, y_e), beta, e_r, e_l, corrected)


def mean_odometry(estimates: Sequence[Odometry]) -> Odometry:
    """The mean of independent estimates (each pass's own result)."""
    if not estimates:
        raise ValueError("no estimates")
    return Odometry(statistics.fmean(e.right_radius_multiplier for e in estimates),
                    statistics.fmean(e.left_radius_multiplier for e in estimates),
                    statistics.fmean(e.track_half_width_m for e in estimates))


def _sigma_of_mean(values: Sequence[float]) -> float:
    return statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else math.nan


def _angle_sigmas(cw: Sequence[Point], ccw: Sequence[Point], side_m: float) -> float:
    """1-sigma of alpha (and of beta: the same sums with other signs) from the scatter of the runs.

    Each is the mean of an x- and a y-based estimate, (a +- b) / (-4 L) of two per-direction means.
    """
    var_x = _sigma_of_mean([p[0] for p in cw]) ** 2 + _sigma_of_mean([p[0] for p in ccw]) ** 2
    var_y = _sigma_of_mean([p[1] for p in cw]) ** 2 + _sigma_of_mean([p[1] for p in ccw]) ** 2
    return 0.5 * math.sqrt(var_x + var_y) / (4.0 * side_m)


def umbmark_correction(cw: Sequence[Point], ccw: Sequence[Point], side_m: float, odometry: Odometry) -> UmbmarkResult:
    """Step 1 from the return errors eps [m] of the CW and CCW squares of side side_m [m] run on `odometry`."""
    if not (math.isfinite(side_m) and side_m > 0.0):
        raise ValueError(f"side_m: expected > 0, got {side_m!r}")
    x_cw, y_cw = _mean(cw)
    x_ccw, y_ccw = _mean(ccw)
    k = -4.0 * side_m
    alpha_x, alpha_y = (x_cw + x_ccw) / k, (y_cw - y_ccw) / k
    beta_x, beta_y = (x_cw - x_ccw) / k, (y_cw + y_ccw) / k
    alpha = 0.5 * (alpha_x + alpha_y)
    beta = 0.5 * (beta_x + beta_y)
    e_b = (0.5 * math.pi) / (0.5 * math.pi - alpha)
    # E_d = (R_c + E_b l_a) / (R_c - E_b l_a) with R_c = (L/2) / sin(beta/2), written without the
    # division by sin(beta/2) so that beta = 0 gives E_d = 1. E_b l_a: the arcs are driven by the true track.
    b = e_b * odometry.track_half_width_m * math.sin(0.5 * beta)
    e_d = (0.5 * side_m + b) / (0.5 * side_m - b)
    corrected = Odometry(
        right_radius_multiplier=odometry.right_radius_multiplier * 2.0 * e_d / (1.0 + e_d),
        left_radius_multiplier=odometry.left_radius_multiplier * 2.0 / (1.0 + e_d),
        track_half_width_m=e_b * odometry.track_half_width_m,
    )
    e_max = max(math.hypot(x_cw, y_cw), math.hypot(x_ccw, y_ccw))
    sigma = _angle_sigmas(cw, ccw, side_m)
    return UmbmarkResult((x_cw, y_cw), (x_ccw, y_ccw), alpha, beta, (alpha_x, alpha_y), (beta_x, beta_y),
                         e_max, e_b, e_d, corrected, sigma, sigma)


def return_error(true_end: Point, odometry_end: Point) -> Point:
    """eps = true end - odometry end [m], both in the start frame."""
    return (true_end[0] - odometry_end[0], true_end[1] - odometry_end[1])


def square_points(side_m: float, direction: str) -> list[Point]:
    """The corners of a UMBmark square from the mark (0, 0), heading +x: CW turns right first."""
    sign = -1.0 if direction == "cw" else 1.0
    return [(0.0, 0.0), (side_m, 0.0), (side_m, sign * side_m), (0.0, sign * side_m), (0.0, 0.0)]
