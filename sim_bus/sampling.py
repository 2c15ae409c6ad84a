"""What the emulated devices read of the plant: one wheel's state, sampled when they need it.

A device never holds the plant; it gets a `SampleFn` for its wheel and calls it at the instant
its protocol samples (an ODrive encoder frame, a CiA 402 SYNC, a RoboClaw read request).
"""

from __future__ import annotations

from collections.abc import Callable

from sim_bus.plant import Plant

SampleFn = Callable[[], tuple[float, float]]
"""() -> (a position, wheel speed [rad/s]); which position depends on the sampler."""


def motor_sampler(plant: Plant, name: str) -> SampleFn:
    """() -> (motor position [rev] with the gear applied and the direction not, wheel speed [rad/s])."""
    wheel = plant.wheel(name)

    def sample() -> tuple[float, float]:
        return wheel.motor_position_rev(), wheel.speed_rad_s

    return sample


def angle_sampler(plant: Plant, name: str) -> SampleFn:
    """() -> (wheel angle [rad] ground truth, wheel speed [rad/s])."""
    wheel = plant.wheel(name)
    return lambda: (wheel.angle_rad, wheel.speed_rad_s)
