"""Do a few fixes agree with each other and with the wheels' motion between them? Pure.

# spec: calibration.md §1.8 (re-acquisition). Used for the filter's first pose (start-up: a
# misdetected first fix must not start the filter away from the robot) and after `lost`.
Each candidate is a fix's axle position with the filter's own dead-reckoned pose at its capture
instant. The fixes agree when, after the best rigid fit (rotation and translation) of the
dead-reckoned track onto the fix track, every fix is within spread_sigmas x its tolerance of
the fitted track: the fix's sigma combined with the wheels' doubt over the travel from the
track's centroid (odometry_sigma_per_m x distance). The fitted rotation makes the test blind
to a frame rotated against the odometry (the filter's own heading is still unknown then);
for a robot at rest it is the spread of the fixes about their mean (re-acquisition while held).
Fixes with a heading must also agree in heading offset (fix heading - dead-reckoned heading).
The pose they give, at the newest candidate's instant: the mean over the candidates of the fix
moved by the wheels' motion since (rotated by the mean heading offset; none without headings).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from wmr_drive.core.angles import wrap_to_pi

__all__ = ["Agreed", "Candidate", "agreed_pose"]

Agreed = tuple[float, float, float | None]  # x_m, y_m, theta_rad (None: position-only fixes)


@dataclass(frozen=True, slots=True)
class Candidate:
    """One fix: capture time [s], axle position [m], heading [rad] (None: position-only), sigmas,
    and the filter's dead-reckoned pose (x_m, y_m, theta_rad) at the capture time."""

    t_s: float
    x_m: float
    y_m: float
    theta_rad: float | None
    std_xy_m: float
    std_theta_rad: float | None
    odo: tuple[float, float, float]


def agreed_pose(cands: Sequence[Candidate], spread_sigmas: float,
                odometry_sigma_per_m: float) -> Agreed | None:
    """(x_m, y_m, theta_rad or None) at the newest candidate's instant if they agree, else None."""
    n = len(cands)
    if n == 0:
        return None
    zx = sum(c.x_m for c in cands) / n
    zy = sum(c.y_m for c in cands) / n
    ox = sum(c.odo[0] for c in cands) / n
    oy = sum(c.odo[1] for c in cands) / n
    cross = dot = 0.0
    for c in cands:
        ax, ay, bx, by = c.odo[0] - ox, c.odo[1] - oy, c.x_m - zx, c.y_m - zy
        cross += ax * by - ay * bx
        dot += ax * bx + ay * by
    phi = math.atan2(cross, dot) if cross or dot else 0.0
    cp, sp = math.cos(phi), math.sin(phi)
    for c in cands:
        ax, ay = c.odo[0] - ox, c.odo[1] - oy
        rx, ry = c.x_m - zx - (cp * ax - sp * ay), c.y_m - zy - (sp * ax + cp * ay)
        tolerance = math.hypot(c.std_xy_m, odometry_sigma_per_m * math.hypot(ax, ay))
        if math.hypot(rx, ry) > spread_sigmas * tolerance:
            return None
    agree, offset = _heading_offset(cands, spread_sigmas)
    if not agree:
        return None
    rot = 0.0 if offset is None else offset
    cr, sr = math.cos(rot), math.sin(rot)
    last = max(cands, key=lambda c: c.t_s)
    px = py = 0.0
    for c in cands:
        dx, dy = last.odo[0] - c.odo[0], last.odo[1] - c.odo[1]
        px += c.x_m + cr * dx - sr * dy
        py += c.y_m + sr * dx + cr * dy
    theta = None if offset is None else last.odo[2] + offset
    return (px / n, py / n, theta)


def _heading_offset(cands: Sequence[Candidate], spread_sigmas: float) -> tuple[bool, float | None]:
    """(they agree, the mean heading offset [rad]; None when a candidate has no heading)."""
    offsets: list[float] = []
    sigmas: list[float] = []
    for c in cands:
        if c.theta_rad is None or c.std_theta_rad is None:
            return True, None
        offsets.append(c.theta_rad - c.odo[2])
        sigmas.append(c.std_theta_rad)
    mean = math.atan2(sum(math.sin(o) for o in offsets), sum(math.cos(o) for o in offsets))
    if any(abs(wrap_to_pi(o - mean)) > spread_sigmas * s for o, s in zip(offsets, sigmas, strict=True)):
        return False, None
    return True, mean
