"""Trapezoidal speed profiles: how far along a path the reference is at time t.

A profile covers a distance L [m] (or an angle [rad]: the same maths) starting at speed v0,
moving to the cruise speed v_max at |acceleration| a, cruising, and stopping exactly at L at
deceleration a. Never a speed step, never more than a in magnitude.

- v0 > v_max: the first phase decelerates from v0 to v_max.
- A path too short to reach v_max: a triangle (peak speed sqrt(a L + v0^2 / 2)).
- A path too short to stop from v0 at a (v0^2 / (2 a) > L): the profile starts at the largest
  speed it can stop from, sqrt(2 a L), so that the reference itself never asks for more than a;
  `start_speed` says what it started from.
Units: m, m/s, m/s^2, s (or rad, rad/s, rad/s^2). Pure.
"""

from __future__ import annotations

import math

__all__ = ["TrapezoidProfile"]


def _check(name: str, value: float, *, positive: bool) -> float:
    ok = math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)
    if not ok:
        raise ValueError(f"{name}: expected a finite number {'>' if positive else '>='} 0, got {value!r}")
    return float(value)


class TrapezoidProfile:
    """Distance, speed and acceleration at time t of a start-cruise-stop motion over `length`.

    length: L >= 0; start_speed: v0 >= 0; max_speed: v_max > 0; accel: a > 0 (SI units of the
    quantity moved). After `duration_s` the profile rests at L.
    """

    __slots__ = (
        "_a", "_a0", "_s1", "_s_brake", "_t1", "_t2", "_v0", "accel", "duration_s", "length", "max_speed", "peak_speed",
    )

    def __init__(self, length: float, start_speed: float, max_speed: float, accel: float) -> None:
        self.length = _check("length", length, positive=False)
        v0 = _check("start_speed", start_speed, positive=False)
        self.max_speed = v_max = _check("max_speed", max_speed, positive=True)
        self.accel = a = _check("accel", accel, positive=True)
        v0 = min(v0, math.sqrt(2.0 * a * self.length))  # must be able to stop within L
        # Peak: v_max, or the triangle's top where accelerating and braking distances fill L.
        peak = min(v_max, math.sqrt(a * self.length + 0.5 * v0 * v0)) if v0 <= v_max else v_max
        self._v0 = v0
        self.peak_speed = peak
        self._a = a if peak >= v0 else -a  # phase 1: toward the peak (or down to v_max)
        self._t1 = abs(peak - v0) / a
        self._s1 = (peak * peak - v0 * v0) / (2.0 * self._a) if self._t1 > 0.0 else 0.0
        self._s_brake = peak * peak / (2.0 * a)
        cruise = max(0.0, self.length - self._s1 - self._s_brake)
        self._t2 = self._t1 + (cruise / peak if peak > 0.0 else 0.0)
        self.duration_s = self._t2 + peak / a
        # Acceleration at t = 0 (the first phase's, or the brake's if it starts braking).
        self._a0 = self._a if self._t1 > 0.0 else (0.0 if self._t2 > 0.0 or self.duration_s == 0.0 else -a)

    @property
    def start_speed(self) -> float:
        """The speed the profile starts at (v0, lowered if it could not stop within L)."""
        return self._v0

    def sample(self, t_s: float) -> tuple[float, float, float]:
        """(distance, speed, acceleration) at t_s [s]; before 0: the start, after the end: rest at L."""
        if not t_s > 0.0:  # also NaN
            return (0.0, self._v0, self._a0)
        if t_s < self._t1:
            return (self._v0 * t_s + 0.5 * self._a * t_s * t_s, self._v0 + self._a * t_s, self._a)
        if t_s < self._t2:
            return (self._s1 + self.peak_speed * (t_s - self._t1), self.peak_speed, 0.0)
        if t_s < self.duration_s:
            left = self.duration_s - t_s  # braking: measured back from the end, so the end is exact
            return (self.length - 0.5 * self.accel * left * left, self.accel * left, -self.accel)
        return (self.length, 0.0, 0.0)

    def remaining(self, t_s: float) -> float:
        """Distance still to go at t_s [s]."""
        return self.length - self.sample(t_s)[0]
