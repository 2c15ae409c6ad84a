"""The figure-8: two tangent circles of opposite direction, the calibration excitation path.

A straight line cannot teach the track width and one curvature leaves a direction of the
(C_r, C_l, l_a) space unobservable; a figure-8 turns both ways at the same speed, so all three
odometry parameters are observable (docs/calibration.md, observability). From the start pose
(x0, y0, th0) the robot drives a full circle of radius D to the `first` side (centre on the left
for "ccw"), back through the start point, then a full circle the other way, back at the start
pose: one loop, length 4 pi D. theta_d is unwrapped and continuous: it goes th0 -> th0 +- 2 pi
on the first circle and back to th0 on the second, so it never winds up over many loops.

Pure; units m, s, rad. `sample` is O(1).
"""

from __future__ import annotations

import math

from wmr_drive.core.trajectories import Pose, Reference, Trajectory

__all__ = ["Figure8"]


class Figure8(Trajectory):
    """`loops` figure-8s of circles of radius_m at speed_m_s, the first circle to `first` ("ccw"/"cw")."""

    __slots__ = ("_c1", "_c2", "_circle_m", "_radius", "_sign", "_speed", "_theta0")

    def __init__(self, start_pose: Pose, radius_m: float, speed_m_s: float, loops: float, first: str) -> None:
        x0, y0, th0 = start_pose
        sign = 1.0 if first == "ccw" else -1.0
        # The centres on either side of the start pose, one radius along its left normal (-sin, cos).
        nx, ny = -math.sin(th0), math.cos(th0)
        self._c1 = (x0 + sign * radius_m * nx, y0 + sign * radius_m * ny)
        self._c2 = (x0 - sign * radius_m * nx, y0 - sign * radius_m * ny)
        self._radius, self._speed, self._sign, self._theta0 = radius_m, speed_m_s, sign, th0
        self._circle_m = 2.0 * math.pi * radius_m
        length = loops * 2.0 * self._circle_m
        super().__init__("figure8", length / speed_m_s, (0.0, 0.0, 0.0))
        end = Reference()
        self._at(length, end)
        self._final = (end.x_m, end.y_m, end.theta_rad)

    @property
    def centres(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The first and the second circle's centre (x_m, y_m)."""
        return (self._c1, self._c2)

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        self._at(self._speed * t_s, ref)

    def _at(self, s_m: float, ref: Reference) -> None:
        """The reference s_m [m] along the path (pose, and the velocity of the circle there)."""
        r, sign = self._radius, self._sign
        loop_m = 2.0 * self._circle_m
        along = math.fmod(s_m, loop_m)
        if s_m > 0.0 and along == 0.0:
            along = loop_m  # a whole number of loops: the end of the second circle, not the start
        if along < self._circle_m:
            turn = sign  # first circle
            cx, cy = self._c1
            th = self._theta0 + sign * along / r
        else:
            turn = -sign  # second circle: heading comes back from th0 +- 2 pi to th0
            cx, cy = self._c2
            th = self._theta0 + sign * (2.0 * math.pi - (along - self._circle_m) / r)
        # On a circle of direction `turn`: p = c + turn * D * (sin th, -cos th).
        ref.x_m = cx + turn * r * math.sin(th)
        ref.y_m = cy - turn * r * math.cos(th)
        ref.theta_rad = th
        ref.v_m_s = self._speed
        ref.omega_rad_s = turn * self._speed / r
