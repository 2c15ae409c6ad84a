"""Fault injection for the simulated robot, switchable at run time.

The names match the config's ``sim.faults`` keys (wmr_drive/config/__init__.py, FaultsConfig), but this
module never imports the config: it takes plain values (`FaultParams`) and is switched through
`FaultInjector` attributes or `FaultInjector.set(name, value)` (the hub's out-of-band command).

- drop_fraction: share of frames lost, in both directions (frames to and from the devices).
- delay_s: extra latency [s, simulated time] of every frame the devices send.
- silence: wheels ("right"/"left") whose axes send nothing (they still receive and obey).
- deaf: wheels whose axes receive nothing (they still send): a broken receive line, or a host
  that went quiet for that axis; an enabled drive watchdog then expires.
- error: wheels whose axes fall into an error state (motor failure bit, state IDLE); the error
  stays latched after the fault is removed until the host sends Clear_Errors.
- bus_stopped: nothing in or out of the devices (and the hub relays nothing between clients).
- corrupt_fraction / corrupt_mode: share of device frames sent broken; "length" sends a wrong
  DLC (any device frame), "nan" puts NaN into encoder estimates (only those frames are eligible).

Reboots are events, not levels: `request_reboot(wheel)` (the hub's ``< wmrsim reboot WHEEL >``)
makes that wheel's emulated drive restart at the simulator's next step (`take_reboots`), as after
a brown-out: its configuration is lost and its position counter starts again from 0.

Thread safety: every attribute is replaced as a whole (sets are frozensets) so readers on other
threads see either the old or the new value; the random draws are serialised by a lock. The RNG
is seeded, so the same inputs give the same losses.
"""

from __future__ import annotations

import math
import random
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

WHEELS: tuple[str, str] = ("right", "left")
CorruptMode = Literal["length", "nan"]
TxFate = Literal["send", "silenced", "dropped", "corrupted"]
CORRUPT_MODES: tuple[str, str] = ("length", "nan")
FAULT_NAMES: tuple[str, ...] = (
    "drop_fraction",
    "delay_s",
    "silence",
    "deaf",
    "error",
    "bus_stopped",
    "corrupt_fraction",
    "corrupt_mode",
)


@dataclass(frozen=True, slots=True)
class FaultParams:
    """Initial fault settings (plain values, same names as the config's sim.faults)."""

    drop_fraction: float = 0.0
    delay_s: float = 0.0
    silence: frozenset[str] = field(default_factory=frozenset)
    deaf: frozenset[str] = field(default_factory=frozenset)
    error: frozenset[str] = field(default_factory=frozenset)
    bus_stopped: bool = False
    corrupt_fraction: float = 0.0
    corrupt_mode: CorruptMode = "nan"
    seed: int = 0  # seed of the loss/corruption RNG


def _fraction(name: str, value: Any) -> float:
    x = float(value)
    if not (math.isfinite(x) and 0.0 <= x <= 1.0):
        raise ValueError(f"{name}: expected a fraction in [0, 1], got {value!r}")
    return x


def _wheels(name: str, value: Iterable[str] | str) -> frozenset[str]:
    items = [value] if isinstance(value, str) else list(value)
    out = frozenset(str(w) for w in items)
    bad = sorted(out - set(WHEELS))
    if bad:
        raise ValueError(f"{name}: unknown wheel(s) {bad}, expected a subset of {list(WHEELS)}")
    return out


def _parse_bool(name: str, text: str) -> bool:
    t = text.strip().lower()
    if t in ("1", "true", "yes", "on"):
        return True
    if t in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"{name}: expected true/false, got {text!r}")


def _parse_wheels_text(text: str) -> list[str]:
    """'right,left', 'right left', '[right, left]', 'none', '-' or '' → list of names."""
    t = text.strip().strip("[]")
    parts = [p.strip().strip("'\"") for p in t.replace(",", " ").split()]
    return [p for p in parts if p and p.lower() not in ("none", "-")]


class FaultInjector:
    """The faults in force now; read by the emulated devices on every frame."""

    def __init__(self, params: FaultParams | None = None) -> None:
        p = params if params is not None else FaultParams()
        self._rng = random.Random(p.seed)
        self._rng_lock = threading.Lock()
        self._drop_fraction = 0.0
        self._delay_s = 0.0
        self._silence: frozenset[str] = frozenset()
        self._deaf: frozenset[str] = frozenset()
        self._error: frozenset[str] = frozenset()
        self._corrupt_fraction = 0.0
        self._corrupt_mode: CorruptMode = "nan"
        self._bus_stopped = False
        self._reboots: frozenset[str] = frozenset()
        # True while no fault is in force and no reboot is pending: the devices read this one
        # attribute per frame and skip every other check (each setter below recomputes it).
        self.quiet = True
        self._quiet_lock = threading.Lock()  # the last recomputation runs after the last change
        self.bus_stopped = bool(p.bus_stopped)
        self.drop_fraction = p.drop_fraction
        self.delay_s = p.delay_s
        self.silence = p.silence
        self.deaf = p.deaf
        self.error = p.error
        self.corrupt_fraction = p.corrupt_fraction
        self.corrupt_mode = p.corrupt_mode
        self._reboot_lock = threading.Lock()

    def _update_quiet(self) -> None:
        with self._quiet_lock:
            self.quiet = not (self._bus_stopped or self._drop_fraction > 0.0 or self._delay_s > 0.0 or self._silence
                              or self._deaf or self._error or self._corrupt_fraction > 0.0 or self._reboots)

    # --- validated attributes -------------------------------------------------------------
    @property
    def bus_stopped(self) -> bool:
        """No frame passes either way (an unplugged adapter)."""
        return self._bus_stopped

    @bus_stopped.setter
    def bus_stopped(self, value: bool) -> None:
        self._bus_stopped = bool(value)
        self._update_quiet()

    @property
    def drop_fraction(self) -> float:
        return self._drop_fraction

    @drop_fraction.setter
    def drop_fraction(self, value: float) -> None:
        self._drop_fraction = _fraction("drop_fraction", value)
        self._update_quiet()

    @property
    def delay_s(self) -> float:
        """Extra latency of device frames [s]."""
        return self._delay_s

    @delay_s.setter
    def delay_s(self, value: float) -> None:
        x = float(value)
        if not (math.isfinite(x) and 0.0 <= x <= 3600.0):
            raise ValueError(f"delay_s: expected seconds in [0, 3600], got {value!r}")
        self._delay_s = x
        self._update_quiet()

    @property
    def silence(self) -> frozenset[str]:
        return self._silence

    @silence.setter
    def silence(self, value: Iterable[str] | str) -> None:
        self._silence = _wheels("silence", value)
        self._update_quiet()

    @property
    def deaf(self) -> frozenset[str]:
        return self._deaf

    @deaf.setter
    def deaf(self, value: Iterable[str] | str) -> None:
        self._deaf = _wheels("deaf", value)
        self._update_quiet()

    @property
    def error(self) -> frozenset[str]:
        return self._error

    @error.setter
    def error(self, value: Iterable[str] | str) -> None:
        self._error = _wheels("error", value)
        self._update_quiet()

    @property
    def corrupt_fraction(self) -> float:
        return self._corrupt_fraction

    @corrupt_fraction.setter
    def corrupt_fraction(self, value: float) -> None:
        self._corrupt_fraction = _fraction("corrupt_fraction", value)
        self._update_quiet()

    @property
    def corrupt_mode(self) -> CorruptMode:
        return self._corrupt_mode

    @corrupt_mode.setter
    def corrupt_mode(self, value: str) -> None:
        if value == "length":
            self._corrupt_mode = "length"
        elif value == "nan":
            self._corrupt_mode = "nan"
        else:
            raise ValueError(f"corrupt_mode: expected one of {list(CORRUPT_MODES)}, got {value!r}")

    # --- switching by name (hub command, CLI) ----------------------------------------------
    def set(self, name: str, value: Any) -> None:
        """Set one fault by name; a str value is parsed (e.g. "0.2", "right,left", "true", "none").

        Raises ValueError (unknown name or bad value); nothing changes then.
        """
        if name not in FAULT_NAMES:
            raise ValueError(f"unknown fault {name!r}, expected one of {list(FAULT_NAMES)}")
        if isinstance(value, str):
            if name in ("silence", "deaf", "error"):
                value = _parse_wheels_text(value)
            elif name == "bus_stopped":
                value = _parse_bool(name, value)
            elif name == "corrupt_mode":
                value = value.strip()
            else:
                try:
                    value = float(value)
                except ValueError:
                    raise ValueError(f"{name}: expected a number, got {value!r}") from None
        elif name == "bus_stopped":
            value = bool(value)
        setattr(self, name, value)

    def clear(self) -> None:
        """Remove every fault (the RNG keeps its state)."""
        self.drop_fraction = 0.0
        self.delay_s = 0.0
        self.silence = frozenset()
        self.deaf = frozenset()
        self.error = frozenset()
        self.bus_stopped = False
        self.corrupt_fraction = 0.0

    def snapshot(self) -> dict[str, Any]:
        """The faults in force, as plain JSON-able values."""
        return {
            "drop_fraction": self._drop_fraction,
            "delay_s": self._delay_s,
            "silence": sorted(self._silence),
            "deaf": sorted(self._deaf),
            "error": sorted(self._error),
            "bus_stopped": self.bus_stopped,
            "corrupt_fraction": self._corrupt_fraction,
            "corrupt_mode": self._corrupt_mode,
        }

    # --- draws used by the devices -----------------------------------------------------------
    def _draw(self, fraction: float) -> bool:
        if fraction <= 0.0:
            return False  # no draw: fault-free runs consume no random numbers
        if fraction >= 1.0:
            return True
        with self._rng_lock:
            return self._rng.random() < fraction

    def should_drop(self) -> bool:
        """True if this frame (either direction) is lost."""
        return self._draw(self._drop_fraction)

    def should_corrupt(self) -> bool:
        """True if this eligible device frame is sent broken."""
        return self._draw(self._corrupt_fraction)

    def tx_fate(self, *, silenced: bool, corruptible: bool) -> TxFate:
        """What becomes of one frame a device sends (the bus_stopped check is the caller's).

        silenced: its sender is silenced now; corruptible: it may be sent broken. The checks
        run in this order and draw only when they are reached (drop first, then corruption),
        so every device consumes the seeded RNG alike.
        """
        if silenced:
            return "silenced"
        if self.should_drop():
            return "dropped"
        if corruptible and self.should_corrupt():
            return "corrupted"
        return "send"

    def request_reboot(self, wheel: Iterable[str] | str) -> None:
        """The drive(s) of these wheels reboot at the simulator's next step; ValueError for an unknown wheel."""
        wheels = _wheels("reboot", _parse_wheels_text(wheel) if isinstance(wheel, str) else wheel)
        with self._reboot_lock:
            self._reboots |= wheels
        self._update_quiet()

    def take_reboots(self) -> frozenset[str]:
        """The wheels whose drives must reboot now (each request is handed out once)."""
        if not self._reboots:
            return frozenset()
        with self._reboot_lock:
            wheels, self._reboots = self._reboots, frozenset()
        self._update_quiet()
        return wheels

    def is_silenced(self, wheel: str) -> bool:
        return wheel in self._silence

    def is_deaf(self, wheel: str) -> bool:
        return wheel in self._deaf

    def is_errored(self, wheel: str) -> bool:
        return wheel in self._error
