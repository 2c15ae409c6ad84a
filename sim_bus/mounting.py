"""How an emulated drive's motor is geared to its wheel, shared by every emulated device.

A mount gives the gear ratio (motor turns per wheel turn) and the direction (+1/-1), with
motor rev = direction * gear_ratio * wheel rev. The conversions below are the only place the
devices turn wheel quantities into motor quantities and back, so all of them round alike.
Units: wheel speeds rad/s, motor positions rev, motor speeds rev/s.
"""

from __future__ import annotations

import math
from typing import Final, Protocol

TWO_PI: Final = 2.0 * math.pi


class GearedMount(Protocol):
    """What the conversions need of a mount (ODrive, CiA 402 or RoboClaw channel)."""

    @property
    def gear_ratio(self) -> float:
        """Motor turns per wheel turn."""
        ...

    @property
    def direction(self) -> int:
        """+1/-1: motor rev = direction * gear_ratio * wheel rev."""
        ...


def check_gear_and_direction(gear_ratio: float, direction: int) -> None:
    """Raise ValueError unless gear_ratio is finite and > 0 and direction is +1 or -1."""
    if not (math.isfinite(gear_ratio) and gear_ratio > 0.0):
        raise ValueError(f"gear_ratio must be > 0, got {gear_ratio}")
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction}")


def motor_position_rev(mount: GearedMount, geared_rev: float) -> float:
    """Motor position [motor rev] from the plant's motor position (gear applied, direction not) [rev]."""
    return mount.direction * geared_rev


def motor_speed_rev_s(mount: GearedMount, wheel_rad_s: float) -> float:
    """Motor speed [motor rev/s] from a wheel speed [wheel rad/s]."""
    return mount.direction * wheel_rad_s * mount.gear_ratio / TWO_PI


def wheel_speed_rad_s(mount: GearedMount, motor_rev_s: float) -> float:
    """Wheel speed [wheel rad/s] from a motor speed [motor rev/s]."""
    return motor_rev_s * TWO_PI * mount.direction / mount.gear_ratio
