"""Dead reckoning from wheel encoders (trapezoidal, spec eq. 14) and counter unwrapping.

# spec: docs/controllers.md §3. Per control period n, with wheel angle increments dphi_i(n):
#   s_n = (C1 R dphi_1 + C2 R dphi_2) / 2,  a_n = (C1 R dphi_1 - C2 R dphi_2) / (2 l_a)
#   theta_n = theta_{n-1} + (a_{n-1} + a_n) / 2
#   x_n = x_{n-1} + (s_{n-1} cos theta_{n-1} + s_n cos theta_n) / 2   (y likewise with sin)
# Reading of the spec: averaging consecutive increments makes the estimate describe the robot
# about half a period in the past while it moves (theta lags by a_n/2, position by s_n/2, e.g.
# 0.5 mm at 0.1 m/s and 10 ms); it is exact again once the wheels stop. The sums telescope, so
# nothing accumulates. reset() replaces the pose but keeps the increment history, so a reset
# while moving loses nothing.

Units: m, rad. Pure: no clock; the caller passes continuous wheel angles each period.
"""

from __future__ import annotations

import math

from wmr_drive.core.angles import unwrap_delta
from wmr_drive.core.kinematics import DiffDriveGeometry

__all__ = ["Odometry", "UnwrappedCounter", "unwrap_delta"]


class Odometry:
    """Trapezoidal dead reckoning in the world frame (x, y [m], theta [rad], CCW-positive).

    `update(right_angle_rad, left_angle_rad)` takes the continuous wheel angles [rad]
    (see `UnwrappedCounter` for wrapping counters). The first update after construction or
    `reseed()` only records the angles (no jump, whatever the encoders read). theta is
    unwrapped (continuous, not limited to (-pi, pi]).
    """

    __slots__ = (
        "_cos",
        "_left_prev",
        "_right_prev",
        "_sin",
        "_travel_prev",
        "_turn_prev",
        "geometry",
        "seeded",
        "theta_rad",
        "x_m",
        "y_m",
    )

    def __init__(self, geometry: DiffDriveGeometry, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0) -> None:
        self.geometry = geometry
        self.seeded = False
        self._right_prev = 0.0
        self._left_prev = 0.0
        self._travel_prev = 0.0  # s_{n-1} [m]
        self._turn_prev = 0.0  # a_{n-1} [rad]
        self.x_m = 0.0
        self.y_m = 0.0
        self.theta_rad = 0.0
        self._cos = 1.0
        self._sin = 0.0
        self.reset(x_m, y_m, theta_rad)

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x_m, y_m, theta_rad)."""
        return (self.x_m, self.y_m, self.theta_rad)

    @property
    def last_travel_m(self) -> float:
        """s_n: the distance the wheel centre moved in the last period [m]."""
        return self._travel_prev

    @property
    def last_turn_rad(self) -> float:
        """a_n: the heading change in the last period [rad]."""
        return self._turn_prev

    def reset(self, x_m: float, y_m: float, theta_rad: float) -> None:
        """Set the pose [m, m, rad]; encoder seeding and increment history are kept."""
        if not (math.isfinite(x_m) and math.isfinite(y_m) and math.isfinite(theta_rad)):
            raise ValueError(f"pose: expected finite numbers, got ({x_m!r}, {y_m!r}, {theta_rad!r})")
        self.x_m = float(x_m)
        self.y_m = float(y_m)
        self.theta_rad = float(theta_rad)
        self._cos = math.cos(self.theta_rad)
        self._sin = math.sin(self.theta_rad)

    def reseed(self) -> None:
        """Forget the previous encoder angles: the next update seeds (e.g. after a drive restart)."""
        self.seeded = False
        self._travel_prev = 0.0
        self._turn_prev = 0.0

    def update(self, right_angle_rad: float, left_angle_rad: float) -> None:
        """Advance by one period given the current continuous wheel angles [rad].

        Raises ValueError naming the input if an angle is NaN/inf; the state is then unchanged.
        """
        if not math.isfinite(right_angle_rad):
            raise ValueError(f"right_angle_rad: non-finite wheel angle {right_angle_rad!r}")
        if not math.isfinite(left_angle_rad):
            raise ValueError(f"left_angle_rad: non-finite wheel angle {left_angle_rad!r}")
        if not self.seeded:
            self._right_prev = right_angle_rad
            self._left_prev = left_angle_rad
            self.seeded = True
            return
        travel, turn = self.geometry.forward(right_angle_rad - self._right_prev, left_angle_rad - self._left_prev)
        self._right_prev = right_angle_rad
        self._left_prev = left_angle_rad
        theta = self.theta_rad + 0.5 * (self._turn_prev + turn)
        cos_new = math.cos(theta)
        sin_new = math.sin(theta)
        self.x_m += 0.5 * (self._travel_prev * self._cos + travel * cos_new)
        self.y_m += 0.5 * (self._travel_prev * self._sin + travel * sin_new)
        self.theta_rad = theta
        self._cos = cos_new
        self._sin = sin_new
        self._travel_prev = travel
        self._turn_prev = turn


class UnwrappedCounter:
    """Turns a raw, possibly wrapping position reading into a continuous value.

    raw readings are in the device's native units (counts, turns); `period_native` is the wrap
    period in those units (e.g. 2**32 for a 32-bit counter) or None if it never wraps;
    `scale` converts native units to the output unit (e.g. 2 pi / counts_per_rev / gear_ratio
    for wheel radians). Differences are taken in native units first, then scaled and summed
    in float64, so float32 positions far from zero lose no more than their own step.
    The first reading seeds the output at `raw * scale`; for a wrapping counter the raw value
    is first read as signed (in [-period/2, period/2), i.e. two's complement for 2**32).
    """

    __slots__ = ("_raw_prev", "period_native", "scale", "seeded", "value")

    def __init__(self, scale: float, period_native: float | None = None) -> None:
        if not (math.isfinite(scale) and scale != 0.0):
            raise ValueError(f"scale: expected a finite non-zero number, got {scale!r}")
        if period_native is not None and not (math.isfinite(period_native) and period_native > 0.0):
            raise ValueError(f"period_native: expected a finite number > 0 or None, got {period_native!r}")
        self.scale = scale
        self.period_native = period_native
        self.seeded = False
        self._raw_prev = 0.0
        self.value = 0.0

    def update(self, raw: float) -> float:
        """Feed one raw reading; return the continuous value (raw units * scale)."""
        if not math.isfinite(raw):
            raise ValueError(f"raw: non-finite position reading {raw!r}")
        if not self.seeded:
            self.seeded = True
            self._raw_prev = raw
            signed = raw if self.period_native is None else unwrap_delta(raw, 0.0, self.period_native)
            self.value = signed * self.scale
            return self.value
        if self.period_native is None:
            delta = raw - self._raw_prev
        else:
            delta = unwrap_delta(raw, self._raw_prev, self.period_native)
        self._raw_prev = raw
        self.value += delta * self.scale
        return self.value
