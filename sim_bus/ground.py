"""Wheel-ground contact beyond a constant slip: random slip noise and timed slip events.

A wheel's encoder measures how far it turned; how far its contact point travelled on the
ground differs by

- slip noise: a zero-mean random error whose variance grows with the distance rolled
  (Chong & Kleeman 1997): over a rim travel d [m] the ground travel gets an error
  N(0, k |d|), k = `slip_noise_m` [m] (k = 2.5e-5 m: 5 mm per wheel per metre, about
  0.6 deg of heading per metre on a 0.32 m half track). Each wheel draws independently,
  once per plant step, so the error is a random walk in distance whatever the step size;
- slip events: during [start_s, start_s + duration_s) one wheel loses `fraction` of its ground
  travel (a patch of ice, a bump, a push), then grips again.

A constant slip (the plant's `slip_fraction`) is a radius change, which a calibration learns;
these are what it must not learn. Units: m, s. The RNG is seeded: the same inputs give the same
path. With the defaults nothing is drawn and the plant moves exactly as without this module.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

GROUND_WHEELS: tuple[str, str] = ("right", "left")


@dataclass(frozen=True, slots=True)
class SlipEvent:
    """One wheel slips by `fraction` (0..1 of its ground travel lost) from start_s for duration_s [s]."""

    wheel: str
    start_s: float
    duration_s: float
    fraction: float

    def __post_init__(self) -> None:
        if self.wheel not in GROUND_WHEELS:
            raise ValueError(f"slip event wheel: expected one of {list(GROUND_WHEELS)}, got {self.wheel!r}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ValueError(f"slip event start_s: expected seconds >= 0, got {self.start_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f"slip event duration_s: expected seconds > 0, got {self.duration_s!r}")
        if not (math.isfinite(self.fraction) and 0.0 <= self.fraction <= 1.0):
            raise ValueError(f"slip event fraction: expected a fraction in [0, 1], got {self.fraction!r}")

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class GroundParams:
    """slip_noise_m: k [m], the variance of a wheel's ground travel per metre rolled; slip_events;
    seed: of the slip-noise RNG (its own stream: fault injection draws are unaffected)."""

    slip_noise_m: float = 0.0
    slip_events: tuple[SlipEvent, ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.slip_noise_m) and self.slip_noise_m >= 0.0):
            raise ValueError(f"slip_noise_m: expected a variance per metre >= 0, got {self.slip_noise_m!r}")

    @property
    def active(self) -> bool:
        """False: the ground adds nothing (the plant skips it entirely)."""
        return self.slip_noise_m > 0.0 or bool(self.slip_events)


class Ground:
    """Turns each wheel's rim travel over a plant step into its ground travel."""

    __slots__ = ("_events", "_k", "_rng")

    def __init__(self, params: GroundParams) -> None:
        self._k = params.slip_noise_m
        self._events = {w: tuple(e for e in params.slip_events if e.wheel == w) for w in GROUND_WHEELS}
        # A string seed: a stream of its own, reproducible across Python versions (sha512 of the text).
        self._rng = random.Random(f"ground:{params.seed}")

    def ground_travel_m(self, wheel: str, rim_m: float, t0_s: float, dt_s: float) -> float:
        """The ground travel [m] of `wheel` whose rim rolled rim_m [m] over [t0_s, t0_s + dt_s]."""
        d = rim_m
        t1_s = t0_s + dt_s
        for event in self._events[wheel]:
            overlap = min(t1_s, event.end_s) - max(t0_s, event.start_s)
            if overlap > 0.0:
                # The share of this step inside the event loses `fraction`: exact in distance for
                # the constant speed of a step, whatever the step boundaries.
                d -= rim_m * event.fraction * overlap / dt_s
        if self._k > 0.0 and d != 0.0:
            d += self._rng.gauss(0.0, math.sqrt(self._k * abs(d)))
        return d
