"""Speeds and step plans within the limits (pure).

Every move commission makes is a pair of wheel speeds held for a while. `safe_speeds` scales a
wanted pair down until it is within the config's limits (wheel speed, the robot's linear and
angular speed) and at most MAX_RIM_SPEED_M_S at either rim; the dynamics plan steps each wheel
up and down at two amplitudes, both well away from zero (static friction) and well below the
speed limit (no saturation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_drive.core.state_machine_types import WHEEL_TEST_MAX_RIM_SPEED_M_S

__all__ = ["MAX_RIM_SPEED_M_S", "SpeedLimits", "dynamics_amplitudes", "safe_speeds", "step_plan"]

MAX_RIM_SPEED_M_S = WHEEL_TEST_MAX_RIM_SPEED_M_S  # commissioning's own cap [m/s]
_MARGIN = 0.98  # below each limit, not on it (rounding) [-]


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    """The config's limits and geometry as the daemon holds them."""

    wheel_speed_rad_s: float
    linear_speed_m_s: float
    angular_speed_rad_s: float
    right_radius_m: float
    left_radius_m: float
    track_half_width_m: float


def safe_speeds(right_rad_s: float, left_rad_s: float, lim: SpeedLimits) -> tuple[float, float]:
    """(right, left) [rad/s] scaled by one factor <= 1 so every limit holds with a margin."""
    rim_r, rim_l = right_rad_s * lim.right_radius_m, left_rad_s * lim.left_radius_m
    v = abs(rim_r + rim_l) / 2.0
    omega = abs(rim_r - rim_l) / (2.0 * lim.track_half_width_m)
    factor = 1.0
    for value, limit in ((max(abs(right_rad_s), abs(left_rad_s)), lim.wheel_speed_rad_s),
                         (max(abs(rim_r), abs(rim_l)), MAX_RIM_SPEED_M_S),
                         (v, lim.linear_speed_m_s), (omega, lim.angular_speed_rad_s)):
        if value > 0.0:
            factor = min(factor, _MARGIN * limit / value)
    return right_rad_s * factor, left_rad_s * factor


def dynamics_amplitudes(radius_m: float, lim: SpeedLimits) -> tuple[float, float]:
    """The two step amplitudes [rad/s] of one wheel (the other at zero): the larger at 80 % of the
    rim cap or 40 % of the wheel speed limit, whichever is lower; the smaller half of it."""
    high = min(0.8 * MAX_RIM_SPEED_M_S / radius_m, 0.4 * lim.wheel_speed_rad_s)
    probe = safe_speeds(high, 0.0, lim) if radius_m == lim.right_radius_m else safe_speeds(0.0, high, lim)
    high = max(abs(probe[0]), abs(probe[1]))
    if not (math.isfinite(high) and high > 0.0):
        raise ValueError(f"dynamics_amplitudes: no step fits the limits ({lim})")
    return high / 2.0, high


def step_plan(low_rad_s: float, high_rad_s: float, hold_s: float) -> list[tuple[float, float]]:
    """(speed [rad/s], hold [s]) pairs: up, back to zero, down, back to zero, at each amplitude; the
    moves cancel, so a robot on the floor ends where it started (up to its own errors)."""
    plan: list[tuple[float, float]] = []
    for amplitude in (low_rad_s, high_rad_s):
        for speed in (amplitude, 0.0, -amplitude, 0.0):
            plan.append((speed, hold_s))
    return plan
