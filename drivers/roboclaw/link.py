"""The serial link's state for `RoboclawPort.link_status()`, and when to retry a vanished port.

A port that vanished (adapter unplugged, pty closed) is "lost" until the first reopen attempt,
"reconnecting" while attempts fail, "connected" once it is open again. Attempts are spaced by
`drivers.can_link.Backoff`: the first `reopen_interval_s` after the loss, then doubling to 2 s.
Written by the port's I/O side only; the control thread reads whole fields.
"""

from __future__ import annotations

import math

from drivers.base import LINK_CONNECTED, LINK_LOST, LINK_RECONNECTING, LinkState, LinkStatus
from drivers.can_link import BACKOFF_MAX_S, Backoff

__all__ = ["LinkReporting", "SerialLink"]


class SerialLink:
    """State, last error and retry schedule of one serial link."""

    def __init__(self, reopen_interval_s: float, *, open_now: bool) -> None:
        self._backoff = Backoff(reopen_interval_s, max(BACKOFF_MAX_S, reopen_interval_s))
        self.state: LinkState = LINK_CONNECTED if open_now else LINK_LOST
        self.error = "" if open_now else "not open"
        self.retry_at_s = -math.inf  # the next reopen attempt [s, port clock]

    def lost(self, why: str, now_s: float) -> float:
        """The port vanished at now_s [s]; the delay until the first reopen attempt [s]."""
        self.state = LINK_LOST
        self.error = why
        delay_s = self._backoff.take()
        self.retry_at_s = now_s + delay_s
        return delay_s

    def due(self, now_s: float) -> bool:
        """True if a reopen attempt is due at now_s [s] (the link is then reconnecting)."""
        if now_s < self.retry_at_s:
            return False
        self.state = LINK_RECONNECTING
        return True

    def failed(self, now_s: float) -> bool:
        """The attempt at now_s [s] failed: the next one waits longer. Returns False (for the caller)."""
        self.retry_at_s = now_s + self._backoff.take()
        return False

    def back(self) -> None:
        """The port is open again."""
        self.state = LINK_CONNECTED
        self._backoff.reset()


class LinkReporting:
    """`link_status()` for a port holding a `SerialLink` in `_link` and its loss and reopen counters."""

    name: str
    _link: SerialLink
    port_lost_events: int
    reopens: int

    def link_status(self) -> LinkStatus:
        """connected / lost / reconnecting, what broke the port last, and its loss and reopen counts."""
        link = self._link
        return LinkStatus(name=f"serial {self.name}", state=link.state, error=link.error,
                          losses=self.port_lost_events, reconnects=self.reopens)
