"""What every wheel drive repeats, whatever its protocol: shared by odrive/, cia402/ and roboclaw/.

- `STATUS_BEFORE_CONTACT`: the status a drive reports before it has heard from the hardware.
- `EnableLatch`: the enable bookkeeping (requested -> armed -> dropped).
- `WheelScaling`: gear ratio and mounting direction, validated, and the conversion between the
  drive's units (motor turns or encoder counts) and wheel rad, rad/s.
- `CounterUnwrapper`: a continuous count from a counter register that wraps (u32, i32, ...).

Pure: no I/O, no clock, no threads.
"""

from __future__ import annotations

import math
from typing import Final, Literal

from drivers.base import DriveStatus

__all__ = ["STATUS_BEFORE_CONTACT", "CounterUnwrapper", "EnableLatch", "WheelScaling"]

STATUS_BEFORE_CONTACT: Final = DriveStatus(
    armed=False, state="UNKNOWN", error_code=0, error_text="", alive_stamp_s=None
)
"""Not armed, state UNKNOWN, no error and no proof of life yet (frozen, so one instance serves all)."""


class EnableLatch:
    """Whether the host asked a drive to arm (`requested`) and the drive confirmed it (`armed`).

    `request()` starts an arming attempt (not armed until confirmed); `update(ok)` takes the
    drive's latest report: the first ok report after a request arms it, and an armed drive
    whose report is not ok is dropped, i.e. stays down until the next `request()` (a drive that
    fell out of closed loop re-arms deliberately only). `drop()` ends both at once.
    """

    __slots__ = ("armed", "requested")

    def __init__(self) -> None:
        self.requested = False
        self.armed = False

    def request(self) -> None:
        """An arming attempt starts: requested, not armed until a report confirms it."""
        self.requested = True
        self.armed = False

    def drop(self) -> None:
        """Neither requested nor armed (disable, e-stop, fault, lost link)."""
        self.requested = False
        self.armed = False

    def update(self, ok: bool, *, may_arm: bool = True) -> bool:
        """Take one report: drop if armed and not `ok`, else arm if requested, `ok` and `may_arm`.

        Returns True if this report dropped an armed drive.
        """
        if self.armed and not ok:
            self.drop()
            return True
        if self.requested and ok and may_arm:
            self.armed = True
        return False


class WheelScaling:
    """A drive's units (motor turns, or encoder counts) <-> wheel rad and rad/s.

    gear_ratio: motor turns per wheel turn (finite, > 0).
    direction: +1 if a positive motor turn drives the wheel forward, -1 if mirrored.
    counts_per_rev: drive units per motor turn (encoder counts), or None when the drive speaks
        motor turns (1 unit = 1 rev).
    reciprocal: which of the two factors is computed as 1 / the other ("to_wheel": rad per
        unit = 1 / units per rad; "to_motor": units per rad = 1 / rad per unit), or None to
        compute both directly. Each driver keeps the order it has always used, so that every
        value stays bit-identical (golden CSVs pin them); mathematically all three are equal.

    Raises ValueError naming the drive `name` for a bad counts_per_rev, gear_ratio or direction
    (checked in that order).
    """

    __slots__ = ("counts_per_rev", "direction", "gear_ratio", "rad_per_unit", "units_per_rad")

    def __init__(
        self,
        name: str,
        gear_ratio: float,
        direction: int,
        *,
        counts_per_rev: int | None = None,
        reciprocal: Literal["to_wheel", "to_motor"] | None = None,
    ) -> None:
        if counts_per_rev is not None and counts_per_rev < 1:
            raise ValueError(f"{name}: counts_per_rev must be >= 1, got {counts_per_rev}")
        if not (math.isfinite(gear_ratio) and gear_ratio > 0.0):
            raise ValueError(f"{name}: gear_ratio must be finite and > 0, got {gear_ratio!r}")
        if direction not in (1, -1):
            raise ValueError(f"{name}: direction must be +1 or -1, got {direction!r}")
        self.counts_per_rev = counts_per_rev
        self.gear_ratio = float(gear_ratio)
        self.direction = direction
        # The unit's share of a motor turn times the gear: drive units per wheel turn.
        units_per_wheel_rev = self.gear_ratio if counts_per_rev is None else counts_per_rev * self.gear_ratio
        if reciprocal == "to_motor":
            self.rad_per_unit = 2.0 * math.pi * direction / units_per_wheel_rev
            self.units_per_rad = 1.0 / self.rad_per_unit
        elif reciprocal == "to_wheel":
            self.units_per_rad = units_per_wheel_rev * direction / (2.0 * math.pi)
            self.rad_per_unit = 1.0 / self.units_per_rad
        else:
            self.rad_per_unit = 2.0 * math.pi * direction / units_per_wheel_rev
            self.units_per_rad = units_per_wheel_rev * direction / (2.0 * math.pi)

    def to_wheel(self, units: float) -> float:
        """Wheel rad (or rad/s) of a drive position (or speed) in drive units (or units/s)."""
        return units * self.rad_per_unit

    def to_motor(self, wheel: float) -> float:
        """Drive units (or units/s) of a wheel angle [rad] (or speed [rad/s]), unrounded."""
        return wheel * self.units_per_rad


class CounterUnwrapper:
    """A continuous count [counts] from a `bits`-bit counter register that wraps.

    Each step is the shortest signed modular difference to the previous reading, which is
    right whenever the counter moved less than half its range (2**(bits-1)) between two
    readings: 2**31 counts are 5e5 motor turns at 4096 counts/turn, and the drivers read every
    cycle. The first reading is taken as is. `signed` says whether the register reads
    -2**(bits-1)..2**(bits-1)-1 (e.g. CiA 402's i32 position) or 0..2**bits-1 (RoboClaw's u32);
    it only decides where a wrap is counted: the count itself is the same either way.
    """

    __slots__ = ("_half", "_last_raw", "_low", "_mask", "_rebase", "_total", "last_wrap", "wraps")

    def __init__(self, bits: int = 32, *, signed: bool = False) -> None:
        if bits < 2:
            raise ValueError(f"a counter needs at least 2 bits, got {bits}")
        self._mask = (1 << bits) - 1
        self._half = 1 << (bits - 1)
        self._low = -self._half if signed else 0
        self._last_raw: int | None = None
        self._total = 0
        self._rebase = False
        self.wraps = 0  # register wraps crossed, either direction
        self.last_wrap = 0  # the latest step's wrap: +1 past the top, -1 past the bottom, 0 none

    @property
    def started(self) -> bool:
        """True once a first reading was taken."""
        return self._last_raw is not None

    @property
    def last_raw(self) -> int | None:
        """The last reading, reduced to the register's range (None before the first)."""
        return self._last_raw

    def rebase_next(self) -> None:
        """The register restarted (its device rebooted): the next reading continues the count
        where it was instead of jumping to the restarted value (no effect before the first)."""
        self._rebase = self._last_raw is not None

    def update(self, raw: int) -> int:
        """Take one register reading (any int: reduced to the register's range); the continuous count."""
        raw = ((raw - self._low) & self._mask) + self._low
        if self._rebase:
            self._rebase = False
            self._last_raw = raw
        last = self._last_raw
        self._last_raw = raw
        if last is None:
            self._total = raw
            self.last_wrap = 0
            return self._total
        delta = ((raw - last + self._half) & self._mask) - self._half
        end = last + delta
        self.last_wrap = 1 if end > self._low + self._mask else -1 if end < self._low else 0
        if self.last_wrap:
            self.wraps += 1
        self._total += delta
        return self._total
