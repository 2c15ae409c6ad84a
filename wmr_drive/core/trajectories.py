"""Reference trajectories: geometry and speed profile, sampled in time. Pure: no I/O, no clock.

# spec: docs/controllers.md §4. A trajectory gives, at time t [s] since it started, the reference
# pose (x_d, y_d [m], theta_d [rad]), velocity (v_r [m/s], omega_r [rad/s]) and acceleration
# (a_r [m/s^2], alpha_r [rad/s^2], for feed-forward); after its end it holds the final pose at
# rest. theta_d is unwrapped and continuous, on the branch nearest the start heading, so
# theta_d - theta_0 (the proposed controller's E_ref) never carries a spurious 2 pi.

Every moving kind follows a trapezoidal speed profile along its path (wmr_drive.core.profile):
it starts from the robot's current speed, reaches its cruise speed at `MotionLimits.accel_m_s2`
and stops at its end the same way, so the reference never steps in speed. `stopping(t)` turns
any trajectory into one that leaves it at t and decelerates along the same path to rest.

Builders: `line`, `circle`, `waypoints` (wmr_drive.core.waypoints), `hold_at`, `decelerate`.
Parsing of wire mappings lives in wmr_drive.runtime.trajectory_specs, not here.
`sample(t_s)` is O(1) (O(log n) for waypoints) and allocation-free when `out` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.angles import unwrap_near
from wmr_drive.core.profile import TrapezoidProfile

__all__ = [
    "MotionLimits",
    "Reference",
    "Trajectory",
    "TrajectoryError",
    "circle",
    "circle_start",
    "decelerate",
    "hold_at",
    "line",
]

Pose = tuple[float, float, float]


class TrajectoryError(ValueError):
    """An invalid trajectory; the message starts with the offending field, e.g. `speed: ...`."""


@dataclass(init=False, slots=True)
class Reference:
    """The reference at one instant: pose [m, m, rad] (theta unwrapped), velocity [m/s, rad/s]
    and acceleration [m/s^2, rad/s^2]."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_m_s: float = 0.0
    omega_rad_s: float = 0.0
    a_m_s2: float = 0.0
    alpha_rad_s2: float = 0.0

    def __init__(self, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0, v_m_s: float = 0.0,
                 omega_rad_s: float = 0.0, a_m_s2: float = 0.0, alpha_rad_s2: float = 0.0) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.x_m = x_m
        self.y_m = y_m
        self.theta_rad = theta_rad
        self.v_m_s = v_m_s
        self.omega_rad_s = omega_rad_s
        self.a_m_s2 = a_m_s2
        self.alpha_rad_s2 = alpha_rad_s2


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """How hard a reference may move: along the path [m/s^2], turning [rad/s, rad/s^2].

    The defaults are the config's (`limits.linear_accel_m_s2`, `limits.angular_speed_rad_s`);
    angular_accel_rad_s2 defaults to accel / l_a with Table I's l_a = 0.32 m, so that turning on
    the spot accelerates each wheel's rim at `accel_m_s2` too (the runtime passes its own l_a).
    """

    accel_m_s2: float = 0.5
    angular_speed_rad_s: float = 6.0
    angular_accel_rad_s2: float = 0.5 / 0.32

    def __post_init__(self) -> None:
        for name in ("accel_m_s2", "angular_speed_rad_s", "angular_accel_rad_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise TrajectoryError(f"{name}: expected a finite number > 0, got {value!r}")


def _arc_offset(s_m: float, kappa: float, theta0: float) -> tuple[float, float]:
    """Displacement (dx, dy) [m] after s_m along an arc of curvature kappa [1/m] from heading theta0.

    The chord s * sinc(k s / 2) in the direction theta0 + k s / 2: exact, and stable for k -> 0.
    """
    half = 0.5 * kappa * s_m
    chord = s_m if abs(half) < 1e-9 else s_m * math.sin(half) / half
    return (chord * math.cos(theta0 + half), chord * math.sin(theta0 + half))


class Trajectory:
    """A reference trajectory started at t = 0. Subclasses implement `_sample_moving`/`_stop_state`."""

    __slots__ = ("_final", "_next", "circle_direction", "circle_radius_m", "duration_s", "kind")

    def __init__(self, kind: str, duration_s: float, final_pose: Pose) -> None:
        self._next = Reference()  # scratch for the period-mean acceleration (control thread only)
        self.kind = kind
        self.duration_s = duration_s  # [s], including the speed profile; 0 for hold
        self.circle_radius_m: float | None = None  # D [m] for circles (the literal compensator needs it)
        self.circle_direction: str | None = None  # "ccw" / "cw" for circles
        self._final = final_pose

    @property
    def final_pose(self) -> Pose:
        """(x_m, y_m, theta_rad) held after the end."""
        return self._final

    def progress(self, t_s: float) -> float:
        """Fraction of the trajectory done at t_s [s], 0..1 (1 for hold)."""
        if self.duration_s <= 0.0 or t_s >= self.duration_s:
            return 1.0
        return max(0.0, t_s / self.duration_s)

    def sample(self, t_s: float, out: Reference | None = None, period_s: float = 0.0) -> Reference:
        """The reference at t_s [s] since start (clamped to >= 0); fills and returns `out` if given.

        period_s > 0 [s]: a_m_s2 and alpha_rad_s2 are the mean accelerations over the coming
        period [t_s, t_s + period_s], (v(t + T) - v(t)) / T: what a controller that holds its
        command for one period must add to reach the reference speed at the next sample, also
        across a profile's phase change (the instantaneous value there is off for a fraction of
        the period, which leaves a speed offset).
        """
        ref = self._fill(t_s, out if out is not None else Reference())
        if period_s > 0.0:
            nxt = self._fill(t_s + period_s, self._next)
            ref.a_m_s2 = (nxt.v_m_s - ref.v_m_s) / period_s
            ref.alpha_rad_s2 = (nxt.omega_rad_s - ref.omega_rad_s) / period_s
        return ref

    def _fill(self, t_s: float, ref: Reference) -> Reference:
        # NaN holds the end too; so does any time for a hold, which has no moving part (even t < 0).
        if not t_s < self.duration_s or self.duration_s <= 0.0:
            ref.x_m, ref.y_m, ref.theta_rad = self._final
            ref.v_m_s = ref.omega_rad_s = ref.a_m_s2 = ref.alpha_rad_s2 = 0.0
            return ref
        self._sample_moving(t_s if t_s > 0.0 else 0.0, ref)
        return ref

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        raise NotImplementedError

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        """The reference at t_s and how far [m, or rad when turning on the spot] the current
        piece of path still goes (math.inf: no end to respect)."""
        return (self.sample(t_s), math.inf)

    def stopping(self, t_s: float, limits: MotionLimits) -> Trajectory:
        """This trajectory until t_s [s], then decelerating along the same path to rest.

        Same time base (t = 0 is still this trajectory's start), so a controller tracking it
        needs no restart. Deceleration: limits.accel_m_s2 (angular_accel_rad_s2 when turning on
        the spot), or harder if the current piece of path (a line's end, a waypoint corner) comes
        first; never harder than this trajectory's own braking.
        """
        if not t_s < self.duration_s:
            return self
        t_s = max(0.0, t_s)
        ref, remaining = self._stop_state(t_s)
        tail = _Decelerate("stop", ref, limits, remaining)
        return _Stopping(self, t_s, tail)


class _Line(Trajectory):
    """A straight segment under a trapezoidal profile; heading constant."""

    __slots__ = ("_heading", "_profile", "_ux", "_uy", "_x0", "_y0")

    def __init__(self, start: tuple[float, float], end: tuple[float, float], profile: TrapezoidProfile,
                 heading_rad: float) -> None:
        length = profile.length
        self._x0, self._y0 = start
        self._ux, self._uy = (end[0] - start[0]) / length, (end[1] - start[1]) / length
        self._heading = heading_rad
        self._profile = profile
        super().__init__("line", profile.duration_s, (end[0], end[1], heading_rad))

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        s, v, a = self._profile.sample(t_s)
        ref.x_m = self._x0 + self._ux * s
        ref.y_m = self._y0 + self._uy * s
        ref.theta_rad = self._heading
        ref.v_m_s, ref.a_m_s2 = v, a
        ref.omega_rad_s = ref.alpha_rad_s2 = 0.0

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        return (self.sample(t_s), self._profile.remaining(t_s))


def line(
    start: tuple[float, float],
    end: tuple[float, float],
    speed_m_s: float,
    *,
    theta0_rad: float = 0.0,
    start_speed_m_s: float = 0.0,
    limits: MotionLimits = MotionLimits(),
) -> Trajectory:
    """From `start` to `end` [m] at up to speed_m_s, starting at start_speed_m_s [m/s].

    The heading is the segment's direction on the branch nearest theta0_rad (the robot's).
    """
    length = math.hypot(end[0] - start[0], end[1] - start[1])
    if not length > 0.0:
        raise TrajectoryError("end: equals the start position (zero-length line)")
    heading = unwrap_near(math.atan2(end[1] - start[1], end[0] - start[0]), theta0_rad)
    profile = TrapezoidProfile(length, max(0.0, start_speed_m_s), speed_m_s, limits.accel_m_s2)
    return _Line(start, end, profile, heading)


class _Circle(Trajectory):
    """p = c + sign D (sin th, -cos th), th = th0 + sign s / D, s from a trapezoidal profile."""

    __slots__ = ("_cx", "_cy", "_profile", "_radius", "_sign", "_theta0")

    def __init__(self, cx: float, cy: float, radius_m: float, sign: float, theta0: float,
                 profile: TrapezoidProfile) -> None:
        th_end = theta0 + sign * profile.length / radius_m
        final = (cx + sign * radius_m * math.sin(th_end), cy - sign * radius_m * math.cos(th_end), th_end)
        super().__init__("circle", profile.duration_s, final)
        self.circle_radius_m = radius_m
        self.circle_direction = "ccw" if sign > 0 else "cw"
        self._cx, self._cy, self._radius, self._sign = cx, cy, radius_m, sign
        self._theta0, self._profile = theta0, profile

    @property
    def centre(self) -> tuple[float, float]:
        """Circle centre (x_m, y_m)."""
        return (self._cx, self._cy)

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        s, v, a = self._profile.sample(t_s)
        k = self._sign / self._radius  # signed curvature [1/m]
        th = self._theta0 + k * s
        d = self._sign * self._radius
        ref.x_m = self._cx + d * math.sin(th)
        ref.y_m = self._cy - d * math.cos(th)
        ref.theta_rad = th
        ref.v_m_s, ref.a_m_s2 = v, a
        ref.omega_rad_s, ref.alpha_rad_s2 = k * v, k * a

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        return (self.sample(t_s), self._profile.remaining(t_s))


def circle_start(start_pose: Pose, direction: str, *, radius_m: float | None = None,
                 centre: tuple[float, float] | None = None) -> tuple[float, float, float, float]:
    """(cx, cy, radius_m, theta_start_rad) of the circle a robot at start_pose starts on.

    By radius: tangent to the start pose, centre on the left for "ccw", on the right for "cw".
    By centre: the circle through the start position; theta_start is the tangent heading of the
    direction of travel there, on the branch nearest the robot's heading.
    """
    x0, y0, th0 = start_pose
    sign = 1.0 if direction == "ccw" else -1.0
    if radius_m is not None:
        return (x0 - sign * radius_m * math.sin(th0), y0 + sign * radius_m * math.cos(th0), radius_m, th0)
    if centre is None:
        raise TrajectoryError("radius: give exactly one of radius or centre")
    cx, cy = centre
    dx, dy = x0 - cx, y0 - cy
    radius = math.hypot(dx, dy)
    if not radius > 0.0:
        raise TrajectoryError("centre: equals the start position (zero radius)")
    # Position on the circle is c + sign * D * (sin th, -cos th): solve for th.
    return (cx, cy, radius, unwrap_near(math.atan2(sign * dx, -sign * dy), th0))


def circle(
    centre: tuple[float, float],
    radius_m: float,
    speed_m_s: float,
    *,
    direction: str = "ccw",
    turns: float = 1.0,
    theta_start_rad: float = 0.0,
    start_speed_m_s: float = 0.0,
    limits: MotionLimits = MotionLimits(),
) -> Trajectory:
    """`turns` turns of a circle around `centre` starting at tangent heading theta_start_rad.

    Speed is capped so that speed / radius stays within limits.angular_speed_rad_s, and the
    path acceleration so that the yaw acceleration stays within limits.angular_accel_rad_s2.
    """
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise TrajectoryError(f"radius: expected a finite number > 0, got {radius_m!r}")
    sign = 1.0 if direction == "ccw" else -1.0
    v_max = min(speed_m_s, limits.angular_speed_rad_s * radius_m)
    accel = min(limits.accel_m_s2, limits.angular_accel_rad_s2 * radius_m)
    profile = TrapezoidProfile(turns * 2.0 * math.pi * radius_m, min(max(0.0, start_speed_m_s), v_max), v_max, accel)
    return _Circle(centre[0], centre[1], radius_m, sign, theta_start_rad, profile)


class _Hold(Trajectory):
    """Stay at one pose."""

    __slots__ = ()

    def __init__(self, x_m: float, y_m: float, theta_rad: float) -> None:
        super().__init__("hold", 0.0, (x_m, y_m, theta_rad))


def hold_at(pose: Pose) -> Trajectory:
    """A trajectory that holds `pose` (x_m, y_m, theta_rad) from t = 0."""
    x, y, th = pose
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise TrajectoryError(f"pose: expected finite numbers, got {pose!r}")
    return _Hold(x, y, th)


# --------------------------------------------------------------------------- stopping
class _Decelerate(Trajectory):
    """From a moving reference state to rest along its current arc (or spin), at constant rate.

    Moving (v != 0): curvature k = omega / v kept, |v| falls at a = accel, lowered so that the
    yaw deceleration k a stays within the angular limit, and raised if `remaining` [m] is too
    short to stop in. Turning on the spot (v = 0): |omega| falls at the angular limit (raised
    likewise for `remaining` [rad]).
    """

    __slots__ = ("_a", "_k", "_rate0", "_sign", "_spin", "_th0", "_x0", "_y0")

    def __init__(self, kind: str, ref: Reference, limits: MotionLimits, remaining: float) -> None:
        self._x0, self._y0, self._th0 = ref.x_m, ref.y_m, ref.theta_rad
        v, omega = ref.v_m_s, ref.omega_rad_s
        self._spin = v == 0.0
        rate0 = abs(omega) if self._spin else abs(v)
        self._sign = math.copysign(1.0, omega if self._spin else v)
        self._k = 0.0 if self._spin else omega / v
        if self._spin:
            a = limits.angular_accel_rad_s2
        else:
            a = limits.accel_m_s2
            if self._k != 0.0:
                a = min(a, limits.angular_accel_rad_s2 / abs(self._k))
        if remaining > 0.0 and rate0 * rate0 > 2.0 * a * remaining:
            a = rate0 * rate0 / (2.0 * remaining)  # the path ends first: brake as it requires
        self._a, self._rate0 = a, rate0
        duration = rate0 / a if rate0 > 0.0 else 0.0
        super().__init__(kind, duration, (0.0, 0.0, 0.0))
        self._final = self._pose_at(duration)

    def _pose_at(self, tau: float) -> Pose:
        q = self._sign * (self._rate0 * tau - 0.5 * self._a * tau * tau)  # signed progress [m or rad]
        if self._spin:
            return (self._x0, self._y0, self._th0 + q)
        dx, dy = _arc_offset(q, self._k, self._th0)
        return (self._x0 + dx, self._y0 + dy, self._th0 + self._k * q)

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        ref.x_m, ref.y_m, ref.theta_rad = self._pose_at(t_s)
        rate = self._sign * (self._rate0 - self._a * t_s)
        acc = -self._sign * self._a
        if self._spin:
            ref.v_m_s = ref.a_m_s2 = 0.0
            ref.omega_rad_s, ref.alpha_rad_s2 = rate, acc
        else:
            ref.v_m_s, ref.a_m_s2 = rate, acc
            ref.omega_rad_s, ref.alpha_rad_s2 = self._k * rate, self._k * acc

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        ref = self.sample(t_s)
        if not t_s < self.duration_s:
            return (ref, 0.0)
        left = self.duration_s - max(0.0, t_s)
        return (ref, 0.5 * self._a * left * left)


class _Stopping(Trajectory):
    """`base` until t_stop [s], then `tail` (a _Decelerate started at t_stop)."""

    __slots__ = ("_base", "_t_stop", "_tail")

    def __init__(self, base: Trajectory, t_stop: float, tail: Trajectory) -> None:
        super().__init__(base.kind, t_stop + tail.duration_s, tail.final_pose)
        self.circle_radius_m, self.circle_direction = base.circle_radius_m, base.circle_direction
        self._base, self._t_stop, self._tail = base, t_stop, tail

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        if t_s < self._t_stop:
            self._base.sample(t_s, ref)
        else:
            self._tail.sample(t_s - self._t_stop, ref)

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        if t_s < self._t_stop:
            return self._base._stop_state(t_s)
        ref, remaining = self._tail._stop_state(t_s - self._t_stop)
        return (ref, remaining)


def decelerate(pose: Pose, v_m_s: float, omega_rad_s: float,
               limits: MotionLimits = MotionLimits()) -> Trajectory:
    """From `pose` moving at (v_m_s, omega_rad_s) to rest along the current arc (kind "stop").

    For a stop while not following a trajectory (teleoperation) or a hold commanded on the move.
    """
    x, y, th = pose
    if not all(math.isfinite(q) for q in (x, y, th, v_m_s, omega_rad_s)):
        raise TrajectoryError(f"pose: expected finite numbers, got {pose!r} at ({v_m_s!r}, {omega_rad_s!r})")
    return _Decelerate("stop", Reference(x, y, th, v_m_s, omega_rad_s), limits, math.inf)
