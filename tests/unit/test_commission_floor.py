"""commission on the floor: pivots to the mapping, the guard, and scales and track from synthetic moves."""

from __future__ import annotations

import math

import pytest

from wmr_drive.tools.commission.findings import DriveRole
from wmr_drive.tools.commission.floor import (
    Guard,
    MoveObservation,
    Pose,
    guard_verdict,
    mean_pose,
    pivot_role,
    solve_geometry,
)

L_M = 0.32


def moved(start: Pose, right_m: float, left_m: float, l_m: float = L_M) -> Pose:
    """The exact pose after the right wheel travelled right_m and the left left_m at a constant ratio."""
    dth = (right_m - left_m) / (2 * l_m)
    ds = (right_m + left_m) / 2
    if abs(dth) < 1e-12:
        fx, fy = ds, 0.0
    else:
        radius = ds / dth
        fx, fy = radius * math.sin(dth), radius * (1 - math.cos(dth))
    c, s = math.cos(start.theta_rad), math.sin(start.theta_rad)
    return Pose(start.x_m + fx * c - fy * s, start.y_m + fx * s + fy * c, start.theta_rad + dth)


START = Pose(1.0, -2.0, 0.7)


@pytest.mark.parametrize(("wheel", "sign"), [("right", 1), ("right", -1), ("left", 1), ("left", -1)])
@pytest.mark.parametrize("drive", ["right", "left"])
def test_a_pivot_tells_the_wheel_and_the_sign(drive: str, wheel: str, sign: int) -> None:
    s = 0.06 * sign
    end = moved(START, s if wheel == "right" else 0.0, s if wheel == "left" else 0.0)
    role, finding = pivot_role(drive, START, end, 0.06, L_M)  # type: ignore[arg-type]
    assert finding is None and role == DriveRole(drive, wheel, sign)  # type: ignore[arg-type]


@pytest.mark.parametrize(("right_m", "left_m", "code", "words"), [
    (0.0, 0.0, "no_motion", "no wheel turned"),
    (0.06, 0.06, "cross_wired", "drove off straight"),
    (0.06, -0.06, "cross_wired", "spun on the spot"),
])
def test_a_pivot_that_is_not_one_stops(right_m: float, left_m: float, code: str, words: str) -> None:
    role, finding = pivot_role("right", START, moved(START, right_m, left_m), 0.06, L_M)
    assert role is None and finding is not None and finding.code == code and finding.stop and words in finding.text


def test_mean_pose_needs_a_heading() -> None:
    pose = mean_pose([(0.0, 1.0, math.pi - 0.1), (2.0, 3.0, -math.pi + 0.1)])
    assert pose is not None and pose.x_m == 1.0 and abs(abs(pose.theta_rad) - math.pi) < 1e-9
    assert mean_pose([]) is None
    with pytest.raises(ValueError, match="heading"):
        mean_pose([(0.0, 0.0, None)])


def test_the_guard() -> None:
    g = Guard(origin=START, start=START, forward_sign=1, turn_sign=1, max_motion_m=0.2)
    assert guard_verdict(g, moved(START, 0.1, 0.0)) is None
    assert "wrong way" in str(guard_verdict(g, moved(START, -0.1, -0.1)))
    assert "turned the wrong way" in str(guard_verdict(g, moved(START, 0.0, 0.1)))
    assert "more than this move" in str(guard_verdict(Guard(START, START, max_motion_m=0.05), moved(START, 0.2, 0.2)))
    far = Guard(origin=START, start=moved(START, 0.45, 0.45))
    assert "edge of the 1 m box" in str(guard_verdict(far, moved(START, 0.55, 0.55)))


def test_scales_and_track_from_pivots_a_spin_and_straights() -> None:
    k_r, k_l, l_m = 1 / 1.08, 1.0, 0.34  # true travel per commanded travel, true half track
    moves = []
    for c in (0.2, 0.2):
        moves.append(MoveObservation("pivot_right", c, 0.0, k_r * c / (2 * l_m), 0.0))
        moves.append(MoveObservation("pivot_left", 0.0, c, k_l * c / (2 * l_m), 0.0))
    moves.append(MoveObservation("spin", 0.2, 0.2, (k_r + k_l) * 0.2 / (2 * l_m), 0.0))
    moves.append(MoveObservation("straight", 0.3, 0.28, 0.0, (k_r * 0.3 + k_l * 0.28) / 2))
    g = solve_geometry(moves)
    assert g.right_scale == pytest.approx(k_r) and g.left_scale == pytest.approx(k_l)
    assert g.track_half_width_m == pytest.approx(l_m)
    with pytest.raises(ValueError, match="straight"):
        solve_geometry(moves[:-1])
    with pytest.raises(ValueError, match="pivot"):
        solve_geometry([moves[0], moves[-1]])


def test_speeds_are_scaled_within_every_limit() -> None:
    from wmr_drive.tools.commission.steps import SpeedLimits, dynamics_amplitudes, safe_speeds, step_plan

    lim = SpeedLimits(wheel_speed_rad_s=20.0, linear_speed_m_s=1.5, angular_speed_rad_s=6.0,
                      right_radius_m=0.11, left_radius_m=0.1, track_half_width_m=0.32)
    right, left = safe_speeds(5.0, -5.0, lim)  # 0.55 m/s at the rim: capped at 0.15 m/s
    assert right * 0.11 <= 0.15 and right / left == pytest.approx(-1.0)
    assert safe_speeds(0.5, 0.0, lim) == (0.5, 0.0)  # already within
    tight = SpeedLimits(1.0, 0.01, 6.0, 0.11, 0.11, 0.32)
    r, _ = safe_speeds(1.2, 0.0, tight)
    assert r <= 1.0 and r * 0.11 / 2 <= 0.01  # the linear limit binds: v = rim / 2 for a pivot
    low, high = dynamics_amplitudes(0.11, lim)
    assert high * 0.11 == pytest.approx(0.12) and low == high / 2
    assert [s for s, _ in step_plan(low, high, 0.8)] == [low, 0.0, -low, 0.0, high, 0.0, -high, 0.0]
