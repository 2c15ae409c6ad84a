"""Angle helpers: wrapping to (-pi, pi], unwrapping near a reference, wrapped counter deltas.

Pure functions on plain floats (radians unless said otherwise).
"""

from __future__ import annotations

import math

__all__ = ["PI", "TWO_PI", "unwrap_delta", "unwrap_near", "wrap_to_pi"]

PI = math.pi
TWO_PI = 2.0 * math.pi


def wrap_to_pi(angle_rad: float) -> float:
    """The angle equivalent to `angle_rad` in (-pi, pi] [rad]. NaN/inf give NaN."""
    # math.remainder is exact and returns a value in [-pi, pi]; fold -pi onto +pi.
    wrapped = math.remainder(angle_rad, TWO_PI)
    return PI if wrapped <= -PI else wrapped


def unwrap_near(angle_rad: float, reference_rad: float) -> float:
    """The angle equivalent to `angle_rad` (mod 2 pi) nearest to `reference_rad` [rad].

    Used to keep headings continuous (unwrapped): a new heading is expressed in the same
    branch as the previous one.
    """
    return reference_rad + wrap_to_pi(angle_rad - reference_rad)


def unwrap_delta(new: float, old: float, period: float) -> float:
    """The change from `old` to `new` of a counter that wraps every `period` units.

    Returns a value in [-period/2, period/2): the shortest step, correct as long as the true
    change per call is under half a period. Works in the counter's native units, so callers
    should difference raw values (e.g. 32-bit encoder counts, or float32 turns) *before*
    converting to radians; exact for integer counters. `period` must be > 0.
    """
    if not period > 0.0:
        raise ValueError(f"period: expected a number > 0, got {period!r}")
    delta = (new - old) % period  # Python's % is in [0, period) for period > 0
    if delta >= 0.5 * period:
        delta -= period
    return float(delta)
