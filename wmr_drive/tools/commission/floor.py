"""On the floor: single-wheel pivots, spins and straight moves judged from the pose fixes (pure).

With true half track l, one wheel travelling s (forward > 0) while the other holds zero turns the
robot by +s/(2l) (the right wheel) or -s/(2l) (the left), its centre moving about s/2 forward. So
the sign of the forward motion says whether "forward" is forward, and the sign of the turn times
it which side the drive turns: one tiny pivot per drive gives the mapping (`pivot_role`). Then the
scales and the track from headings and distances (`solve_geometry`): each pivot gives q_D =
|dtheta| / c_D = k_D / (2 l) (k_D the drive's true travel over its commanded travel c_D), the
spin on the spot q_R c_R + q_L c_L, each straight move its distance d = l (q_R c_R + q_L c_L);
headings come from the fixes and distances need no heading, so a lever arm does not matter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.tools.commission.findings import DriveRole, Finding, Wheel

__all__ = [
    "Geometry",
    "Guard",
    "MoveObservation",
    "Pose",
    "guard_verdict",
    "in_start_frame",
    "mean_pose",
    "pivot_role",
    "solve_geometry",
]

BOX_HALF_M = 0.5  # the robot stays inside a 1 m x 1 m area centred on its start [m]
WRONG_WAY_M = 0.03  # a move the wrong way by more than this stops at once [m]
WRONG_TURN_RAD = 0.1  # a turn the wrong way by more than this stops at once [rad]
MIN_PROBE_MOTION_M = 0.008  # a probe pivot whose centre moved less did not move [m]
MIN_PROBE_TURN_RAD = 0.02  # ... or turned less [rad]


@dataclass(frozen=True, slots=True)
class Pose:
    x_m: float
    y_m: float
    theta_rad: float


def mean_pose(poses: Sequence[tuple[float, float, float | None]]) -> Pose | None:
    """The mean of fixes (x [m], y [m], theta [rad] or None): a circular mean of the headings; None
    without fixes, ValueError when a fix has no heading (the floor mode needs fixes with a heading)."""
    if not poses:
        return None
    if any(th is None for _, _, th in poses):
        raise ValueError("the pose fixes carry no heading (theta_rad): the floor mode needs a source with heading")
    n = len(poses)
    s = sum(math.sin(th) for _, _, th in poses if th is not None)
    c = sum(math.cos(th) for _, _, th in poses if th is not None)
    return Pose(sum(p[0] for p in poses) / n, sum(p[1] for p in poses) / n, math.atan2(s, c))


def in_start_frame(start: Pose, pose: Pose) -> tuple[float, float, float]:
    """`pose` relative to `start`: forward [m], left [m], heading change [rad, wrapped]."""
    dx, dy = pose.x_m - start.x_m, pose.y_m - start.y_m
    c, s = math.cos(start.theta_rad), math.sin(start.theta_rad)
    return dx * c + dy * s, -dx * s + dy * c, wrap_to_pi(pose.theta_rad - start.theta_rad)


def pivot_role(drive: Wheel, start: Pose, end: Pose, commanded_m: float,
               track_half_width_m: float) -> tuple[DriveRole | None, Finding | None]:
    """The wheel a drive turns and its sign, from a small pivot of commanded wheel travel
    commanded_m [m] (> 0: forward), the other wheel at zero; track_half_width_m is the configured l
    (only to tell a pivot from a straight move or a spin). (role, None), or (None, a stop finding)."""
    forward_m, _, turn_rad = in_start_frame(start, end)
    if abs(forward_m) < MIN_PROBE_MOTION_M and abs(turn_rad) < MIN_PROBE_TURN_RAD:
        return None, Finding("no_motion", drive, f"the {drive} drive's pivot moved the robot {forward_m:+.3f} m and "
                             f"{math.degrees(turn_rad):+.1f} deg: no wheel turned (dead drive, brake); stopped",
                             stop=True)
    # a pivot: |turn| * l / |forward| is about 1; a straight move gives ~0, a spin on the spot >> 1
    ratio = abs(turn_rad) * track_half_width_m / max(abs(forward_m), 1e-6)
    if not 0.4 < ratio < 2.5:
        how = "drove off straight" if ratio <= 0.4 else "spun on the spot"
        return None, Finding("cross_wired", drive,
                             f"the {drive} drive alone {how} ({forward_m:+.3f} m, {math.degrees(turn_rad):+.1f} deg): "
                             "both wheels answer its command (cross-wired or a duplicated id); stopped", stop=True)
    sign = 1 if (forward_m > 0.0) == (commanded_m > 0.0) else -1
    wheel: Wheel = "right" if (turn_rad > 0.0) == (forward_m > 0.0) else "left"
    return DriveRole(drive, wheel, sign), None


@dataclass(frozen=True, slots=True)
class Guard:
    """What a move may do: the start of the session (the box), the move's start, the expected
    signs of its forward motion and turn (0: not judged)."""

    origin: Pose
    start: Pose
    forward_sign: int = 0
    turn_sign: int = 0
    max_motion_m: float = math.inf  # no more than this from the move's start [m]


def guard_verdict(guard: Guard, now: Pose) -> str | None:
    """Why the move must stop at once (the box, the wrong way, too far), or None."""
    fx, fy, _ = in_start_frame(guard.origin, now)
    if abs(fx) > BOX_HALF_M or abs(fy) > BOX_HALF_M:
        return f"the robot reached the edge of the {2 * BOX_HALF_M:g} m box ({fx:+.2f}, {fy:+.2f} m from the start)"
    forward_m, left_m, turn_rad = in_start_frame(guard.start, now)
    if guard.forward_sign and guard.forward_sign * forward_m < -WRONG_WAY_M:
        return f"the robot moved the wrong way: {forward_m:+.3f} m along its heading"
    if guard.turn_sign and guard.turn_sign * turn_rad < -WRONG_TURN_RAD:
        return f"the robot turned the wrong way: {math.degrees(turn_rad):+.1f} deg"
    motion_m = math.hypot(forward_m, left_m)
    if motion_m > guard.max_motion_m:
        return f"the robot moved {motion_m:.3f} m, more than this move can ({guard.max_motion_m:.3f} m)"
    return None


@dataclass(frozen=True, slots=True)
class MoveObservation:
    """One move with the mapping known: the magnitudes of each drive's commanded travel [m] (its
    configured radius), and what the fixes showed: |heading change| [rad], |distance| [m]."""

    kind: str  # "pivot_right", "pivot_left" (by configured drive), "spin" or "straight"
    right_m: float
    left_m: float
    turn_rad: float
    distance_m: float


@dataclass(frozen=True, slots=True)
class Geometry:
    """Per configured drive its scale (true travel over commanded), and the true half track [m]."""

    right_scale: float
    left_scale: float
    track_half_width_m: float


def solve_geometry(moves: Sequence[MoveObservation]) -> Geometry:
    """Least squares: q_R, q_L from the pivots' and spins' heading changes, then l from the
    straight moves' distances; ValueError when a kind of move is missing."""
    rows = [(m.right_m if m.kind != "pivot_left" else 0.0, m.left_m if m.kind != "pivot_right" else 0.0, m.turn_rad)
            for m in moves if m.kind in ("pivot_right", "pivot_left", "spin")]
    a11 = sum(r * r for r, _, _ in rows)
    a12 = sum(r * lf for r, lf, _ in rows)
    a22 = sum(lf * lf for _, lf, _ in rows)
    b1 = sum(r * t for r, _, t in rows)
    b2 = sum(lf * t for _, lf, t in rows)
    det = a11 * a22 - a12 * a12
    if not det > 1e-12 * max(a11 * a22, 1e-30):
        raise ValueError("solve_geometry: needs a pivot of each drive")
    q_r = (b1 * a22 - b2 * a12) / det
    q_l = (a11 * b2 - a12 * b1) / det
    straights = [(q_r * m.right_m + q_l * m.left_m, m.distance_m) for m in moves if m.kind == "straight"]
    den = sum(a * a for a, _ in straights)
    if not (den > 0.0 and q_r > 0.0 and q_l > 0.0):
        raise ValueError("solve_geometry: needs a straight move and pivots that turned the robot")
    track_m = sum(a * d for a, d in straights) / den
    return Geometry(2.0 * track_m * q_r, 2.0 * track_m * q_l, track_m)
