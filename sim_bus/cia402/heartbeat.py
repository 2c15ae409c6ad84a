"""CiA 301 heartbeat timing of the emulated drive: its producer (0x1017) and its consumer (0x1016).

Times are simulated seconds. The producer's beats fall at t0 + k * period, k = 1, 2, ...
(k times the period, so no drift accumulates from sums). The consumer watches one node: it
starts at that node's first heartbeat and expires when the gap since the last one reaches the
consumer time.
"""

from __future__ import annotations

import math

from sim_bus.cia402.constants import COB_HEARTBEAT


class HeartbeatProducer:
    """When the drive's own heartbeats are due."""

    def __init__(self) -> None:
        self._period_s = 0.0
        self._t0_s = 0.0
        self._k = 1
        self.next_s = math.inf  # the next beat [s], inf when the producer is off

    def start(self, t_s: float, period_ms: int) -> None:
        """(Re)start at t_s [s] with period_ms [ms] (0: off); the first beat is a period later."""
        self._period_s = period_ms / 1000.0
        self._t0_s = t_s
        self._k = 1
        self.next_s = t_s + self._period_s if period_ms else math.inf

    def take_due(self, until_s: float) -> int:
        """How many beats fall at or before until_s [s] (within 1 ns); they are consumed."""
        n = 0
        while self.next_s <= until_s + 1e-9:
            n += 1
            self._k += 1
            self.next_s = self._t0_s + self._k * self._period_s
        return n


class HeartbeatConsumer:
    """Monitoring of one other node's heartbeat (0x1016:1 = node << 16 | time [ms])."""

    def __init__(self) -> None:
        self.node: int | None = None
        self.timeout_s = 0.0
        self.last_s: float | None = None  # None: not monitoring yet

    def configure(self, value: int) -> None:
        """A write of 0x1016:n; node 0 or time 0 turns monitoring off."""
        node, time_ms = (value >> 16) & 0x7F, value & 0xFFFF
        self.node = node if node and time_ms else None
        self.timeout_s = time_ms / 1000.0
        self.last_s = None

    def reset(self) -> None:
        """Back to the boot defaults (no node watched)."""
        self.node = None
        self.last_s = None

    def cob_id(self) -> int:
        """The id of the watched heartbeat, -1 when none is."""
        return COB_HEARTBEAT + self.node if self.node is not None else -1

    def seen(self, t_s: float) -> None:
        """The watched heartbeat arrived at t_s [s]."""
        self.last_s = t_s

    def next_event_s(self) -> float:
        """When monitoring expires unless a heartbeat comes [s], inf while not monitoring."""
        if self.last_s is None:
            return math.inf
        return self.last_s + self.timeout_s

    def expired(self, t_s: float) -> bool:
        """True once when the gap reaches the timeout at t_s [s]; monitoring restarts with the next beat."""
        if self.last_s is not None and t_s >= self.last_s + self.timeout_s - 1e-12:
            self.last_s = None
            return True
        return False
