"""Wheel and body limits applied after every controller, and the non-finite guards.

# spec: docs/controllers.md §7. Order of `Limiter.apply` (each step keeps the curvature, i.e. the
# ratio of the two wheel speeds, by scaling both wheels by one factor):
#   1. guard: a non-finite command (or dt) is a fault -> output (0, 0), fault text, never NaN;
#   2. body limits |v| <= linear_speed_m_s, |omega| <= angular_speed_rad_s;
#   3. per-wheel limit |w_i| <= wheel_speed_rad_s;
#   4. acceleration |w_i - last_i| <= wheel_accel_rad_s2 * dt relative to the last output:
#      first the largest lambda in [0, 1] with lambda * target within reach of both wheels
#      (the target's curvature exactly); if none exists (e.g. braking hard, or the curvature
#      changes a lot), move from the last output straight toward the target by the largest
#      feasible fraction (both wheels arrive together; braking to (0, 0) then keeps the
#      current arc).
# The limits are convex in wheel space, so step 4 never leaves the box of steps 2-3.
# Where a NaN/inf *measurement* is caught: `measurement_fault()` (the loop/supervisor calls it
# before odometry), Odometry.update (raises ValueError and keeps its state), and finally
# here: anything non-finite that reaches a command faults in `apply`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.kinematics import DiffDriveGeometry

__all__ = ["LimitResult", "Limiter", "measurement_fault"]

# Relative tolerance under which a change is not reported as saturation (float round-off).
_SAT_TOL = 1.0e-12


@dataclass(init=False, slots=True)
class LimitResult:
    """The commands to send [rad/s]; `saturated` if any limit changed them; `fault` text or None."""

    right_rad_s: float
    left_rad_s: float
    saturated: bool = False
    fault: str | None = None

    def __init__(self, right_rad_s: float, left_rad_s: float, saturated: bool = False,
                 fault: str | None = None) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.right_rad_s = right_rad_s
        self.left_rad_s = left_rad_s
        self.saturated = saturated
        self.fault = fault


def measurement_fault(
    right_angle_rad: float, left_angle_rad: float, right_speed_rad_s: float, left_speed_rad_s: float
) -> str | None:
    """None if all wheel measurements are finite, else a fault text naming the first bad one."""
    if not math.isfinite(right_angle_rad):
        return f"right_angle_rad: non-finite measurement {right_angle_rad!r}"
    if not math.isfinite(left_angle_rad):
        return f"left_angle_rad: non-finite measurement {left_angle_rad!r}"
    if not math.isfinite(right_speed_rad_s):
        return f"right_speed_rad_s: non-finite measurement {right_speed_rad_s!r}"
    if not math.isfinite(left_speed_rad_s):
        return f"left_speed_rad_s: non-finite measurement {left_speed_rad_s!r}"
    return None


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


class Limiter:
    """Speed, body and acceleration limits with curvature-preserving scale-down.

    wheel_speed_rad_s: per-wheel |w| limit [rad/s]; wheel_accel_rad_s2: per-wheel |dw/dt| [rad/s^2];
    linear_speed_m_s: |v| [m/s]; angular_speed_rad_s: |omega| [rad/s] (body, via `geometry`).
    The limiter remembers its last output (the acceleration reference); `reset()` sets it.
    A controlled stop is `ramp_to_zero(dt_s)` once per period until `at_rest`.
    """

    __slots__ = (
        "_accel",
        "_omega_max",
        "_v_max",
        "_wheel_max",
        "geometry",
        "last_left_rad_s",
        "last_right_rad_s",
    )

    def __init__(
        self,
        geometry: DiffDriveGeometry,
        wheel_speed_rad_s: float,
        wheel_accel_rad_s2: float,
        linear_speed_m_s: float,
        angular_speed_rad_s: float,
    ) -> None:
        self.geometry = geometry
        self._wheel_max = _positive("wheel_speed_rad_s", wheel_speed_rad_s)
        self._accel = _positive("wheel_accel_rad_s2", wheel_accel_rad_s2)
        self._v_max = _positive("linear_speed_m_s", linear_speed_m_s)
        self._omega_max = _positive("angular_speed_rad_s", angular_speed_rad_s)
        self.last_right_rad_s = 0.0
        self.last_left_rad_s = 0.0

    @property
    def at_rest(self) -> bool:
        """True when the last output was (0, 0)."""
        return self.last_right_rad_s == 0.0 and self.last_left_rad_s == 0.0

    def reset(self, right_rad_s: float = 0.0, left_rad_s: float = 0.0) -> None:
        """Set the last output [rad/s] (e.g. 0 after a fault, or the measured speeds on arming)."""
        if not (math.isfinite(right_rad_s) and math.isfinite(left_rad_s)):
            raise ValueError(f"reset: expected finite wheel speeds, got ({right_rad_s!r}, {left_rad_s!r})")
        self.last_right_rad_s = float(right_rad_s)
        self.last_left_rad_s = float(left_rad_s)

    def ramp_to_zero(self, dt_s: float) -> LimitResult:
        """One period of a controlled stop within the acceleration limit (keeps the current arc)."""
        return self.apply(0.0, 0.0, dt_s)

    def apply(self, right_rad_s: float, left_rad_s: float, dt_s: float) -> LimitResult:
        """Limit the commands (right, left) [rad/s] for a period of dt_s [s]."""
        if not (math.isfinite(right_rad_s) and math.isfinite(left_rad_s)):
            self.last_right_rad_s = self.last_left_rad_s = 0.0
            return LimitResult(0.0, 0.0, True, f"non-finite wheel command (right={right_rad_s!r}, left={left_rad_s!r})")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            self.last_right_rad_s = self.last_left_rad_s = 0.0
            return LimitResult(0.0, 0.0, True, f"dt_s: expected a finite period > 0, got {dt_s!r}")
        right, left = float(right_rad_s), float(left_rad_s)

        # Body limits, then wheel limits: one common factor keeps the curvature.
        v, omega = self.geometry.forward(right, left)
        scale = 1.0
        if abs(v) > self._v_max:
            scale = self._v_max / abs(v)
        if abs(omega) * scale > self._omega_max:
            scale = self._omega_max / abs(omega)
        peak = max(abs(right), abs(left)) * scale
        if peak > self._wheel_max:
            scale *= self._wheel_max / peak
        right *= scale
        left *= scale

        right, left = self._accel_limit(right, left, self._accel * dt_s)
        self.last_right_rad_s = right
        self.last_left_rad_s = left
        tol = _SAT_TOL * (1.0 + abs(right_rad_s) + abs(left_rad_s))
        saturated = abs(right - right_rad_s) > tol or abs(left - left_rad_s) > tol
        return LimitResult(right, left, saturated, None)

    def _accel_limit(self, right: float, left: float, step: float) -> tuple[float, float]:
        """(right, left) moved toward from the last output by at most `step` [rad/s] per wheel."""
        last_r, last_l = self.last_right_rad_s, self.last_left_rad_s
        if abs(right - last_r) <= step and abs(left - last_l) <= step:
            return (right, left)
        # Largest lambda in [0, 1] with |lambda * target_i - last_i| <= step for both wheels.
        lo, hi = 0.0, 1.0
        for target, last in ((right, last_r), (left, last_l)):
            if target == 0.0:
                if abs(last) > step:
                    lo, hi = 1.0, 0.0  # infeasible
                continue
            a = (last - step) / target
            b = (last + step) / target
            lo = max(lo, min(a, b))
            hi = min(hi, max(a, b))
        if lo <= hi:
            return (hi * right, hi * left)
        # Otherwise go straight from the last output toward the target.
        k = step / max(abs(right - last_r), abs(left - last_l))
        return (last_r + k * (right - last_r), last_l + k * (left - last_l))
