"""Differential-drive kinematics with per-wheel radius multipliers.

# spec: docs/controllers.md §2 (eqs. 4, 7). Wheel 1 = RIGHT, wheel 2 = LEFT, theta CCW-positive.
Units: m, rad, m/s, rad/s. Pure: plain floats in and out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["DiffDriveGeometry"]


def _require_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class DiffDriveGeometry:
    """The robot as the controller and odometry believe it to be.

    wheel_radius_m: nominal wheel radius R [m].
    track_half_width_m: l_a, half the distance between the wheel contact points [m].
    right_radius_multiplier / left_radius_multiplier: C1 / C2; the effective radius of a wheel
    is C_i * R (calibration of worn or unequal wheels).
    """

    wheel_radius_m: float
    track_half_width_m: float
    right_radius_multiplier: float = 1.0
    left_radius_multiplier: float = 1.0
    # Cached effective radii C_i * R [m] (derived, not part of equality).
    right_radius_m: float = field(init=False, repr=False, compare=False)
    left_radius_m: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _require_positive("wheel_radius_m", self.wheel_radius_m)
        _require_positive("track_half_width_m", self.track_half_width_m)
        _require_positive("right_radius_multiplier", self.right_radius_multiplier)
        _require_positive("left_radius_multiplier", self.left_radius_multiplier)
        object.__setattr__(self, "right_radius_m", self.right_radius_multiplier * self.wheel_radius_m)
        object.__setattr__(self, "left_radius_m", self.left_radius_multiplier * self.wheel_radius_m)

    def inverse(self, v_m_s: float, omega_rad_s: float) -> tuple[float, float]:
        """Body (v [m/s], omega [rad/s]) -> wheel speeds (right, left) [rad/s].

        omega_1 = (v + l_a omega) / (C1 R), omega_2 = (v - l_a omega) / (C2 R)   (eq. 4)
        """
        turn = self.track_half_width_m * omega_rad_s
        return ((v_m_s + turn) / self.right_radius_m, (v_m_s - turn) / self.left_radius_m)

    def forward(self, right_rad_s: float, left_rad_s: float) -> tuple[float, float]:
        """Wheel speeds (right, left) [rad/s] -> body (v [m/s], omega [rad/s]).

        v = (C1 R w1 + C2 R w2) / 2, omega = (C1 R w1 - C2 R w2) / (2 l_a)   (eq. 7)
        Also maps wheel angle increments [rad] to (distance [m], heading change [rad]).
        """
        rim_right = self.right_radius_m * right_rad_s
        rim_left = self.left_radius_m * left_rad_s
        return (0.5 * (rim_right + rim_left), (rim_right - rim_left) / (2.0 * self.track_half_width_m))
