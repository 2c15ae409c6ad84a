"""The figure-8: two tangent circles of opposite direction, the calibration excitation path.

A straight line cannot teach the track width and one curvature leaves a direction of the
(C_r, C_l, l_a) space unobservable; a figure-8 turns both ways at the same speed, so all three
odometry parameters are observable (docs/calibration.md §2). From the start pose (x0, y0, th0)
the robot drives a full circle of radius D to the `first` side (centre on the left for "ccw"),
back through the start point, then a full circle the other way, back at the start pose: one
loop, 4 pi D long. theta_d is unwrapped and continuous: th0 -> th0 +- 2 pi on the first circle,
back to th0 on the second, so it never winds up over many loops. The speed follows one
trapezoidal profile along the whole path (wmr_drive.core.profile); the curvature steps from
+-1/D to -+1/D where the circles touch (inherent to two tangent circles).

Pure; units m, s, rad. `sample` is O(1).
"""

from __future__ import annotations

import math

from wmr_drive.core.profile import TrapezoidProfile
from wmr_drive.core.trajectories import MotionLimits, Pose, Reference, Trajectory, TrajectoryError

__all__ = ["Figure8", "figure8"]


class Figure8(Trajectory):
    """`loops` figure-8s of circles of radius D, the first circle to `first` ("ccw"/"cw")."""

    __slots__ = ("_c1", "_c2", "_circle_m", "_profile", "_radius", "_sign", "_theta0")

    def __init__(self, start_pose: Pose, radius_m: float, first: str, profile: TrapezoidProfile) -> None:
        x0, y0, th0 = start_pose
        sign = 1.0 if first == "ccw" else -1.0
        # The centres on either side of the start pose, one radius along its left normal (-sin, cos).
        nx, ny = -math.sin(th0), math.cos(th0)
        self._c1 = (x0 + sign * radius_m * nx, y0 + sign * radius_m * ny)
        self._c2 = (x0 - sign * radius_m * nx, y0 - sign * radius_m * ny)
        self._radius, self._sign, self._theta0 = radius_m, sign, th0
        self._circle_m = 2.0 * math.pi * radius_m
        self._profile = profile
        super().__init__("figure8", profile.duration_s, (0.0, 0.0, 0.0))
        end = Reference()
        self._at(profile.length, 0.0, 0.0, end)
        self._final = (end.x_m, end.y_m, end.theta_rad)

    @property
    def centres(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The first and the second circle's centre (x_m, y_m)."""
        return (self._c1, self._c2)

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        s, v, a = self._profile.sample(t_s)
        self._at(s, v, a, ref)

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        return (self.sample(t_s), self._profile.remaining(t_s))

    def _at(self, s_m: float, v: float, a: float, ref: Reference) -> None:
        """The reference s_m [m] along the path moving at v [m/s], accelerating at a [m/s^2]."""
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
            turn = -sign  # second circle: the heading comes back from th0 +- 2 pi to th0
            cx, cy = self._c2
            th = self._theta0 + sign * (2.0 * math.pi - (along - self._circle_m) / r)
        # On a circle of direction `turn`: p = c + turn * D * (sin th, -cos th).
        k = turn / r  # signed curvature [1/m]
        ref.x_m = cx + turn * r * math.sin(th)
        ref.y_m = cy - turn * r * math.cos(th)
        ref.theta_rad = th
        ref.v_m_s, ref.a_m_s2 = v, a
        ref.omega_rad_s, ref.alpha_rad_s2 = k * v, k * a


def figure8(start_pose: Pose, radius_m: float, speed_m_s: float, *, loops: float = 1.0, first: str = "ccw",
            start_speed_m_s: float = 0.0, limits: MotionLimits = MotionLimits()) -> Trajectory:  # noqa: B008
    """`loops` figure-8s through start_pose, at up to speed_m_s, starting at start_speed_m_s [m/s].

    As a circle's: the speed is capped so that speed / radius stays within the angular speed
    limit, and the path acceleration so that the yaw acceleration stays within its limit.
    """
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise TrajectoryError(f"radius: expected a finite number > 0, got {radius_m!r}")
    if not (math.isfinite(loops) and loops > 0.0):
        raise TrajectoryError(f"loops: expected a finite number > 0, got {loops!r}")
    v_max = min(speed_m_s, limits.angular_speed_rad_s * radius_m)
    accel = min(limits.accel_m_s2, limits.angular_accel_rad_s2 * radius_m)
    length = loops * 4.0 * math.pi * radius_m
    profile = TrapezoidProfile(length, min(max(0.0, start_speed_m_s), v_max), v_max, accel)
    return Figure8(start_pose, radius_m, first, profile)
