"""The state machine's view of the links (CAN buses, serial ports) its drives talk through. Pure.

Each cycle the loop hands over every port's `LinkStatus`; `LinkWatch.update` compares it with
the previous cycle's and says what the machine must do in this step:
- `cause`: a link is not connected (lost or reconnecting), or it reported a bus-off or a
  controller restart since the last step: fault now, naming the link and the error;
- `came_back`: a link is connected again: the drives are re-synchronised (zero setpoints and
  disable written over the rebuilt link, then each drive must report again before a reset may
  re-arm; `resync_waiting`);
- a bus-off count that reaches `bus_off_limit` within `bus_off_window_s` latches a fault that no
  reset clears (`latched`): a bus that keeps going bus-off is worse than a dead one;
- `rebooted`: a drive behind them newly reports a reboot (its position counter restarted).

Times are the loop's clock [s]. No I/O, no clock, no threads.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from drivers.base import LINK_CONNECTED, DriveStatus, LinkStatus

__all__ = ["BUS_OFF_LIMIT", "BUS_OFF_WINDOW_S", "LinkEvents", "LinkWatch", "link_text"]

BUS_OFF_LIMIT = 3  # bus-offs ...
BUS_OFF_WINDOW_S = 60.0  # ... within this long [s] latch a fault until the daemon restarts


def link_text(status: LinkStatus) -> str:
    """`link NAME STATE: ERROR`, the way faults and refused resets name a link."""
    error = f": {status.error}" if status.error else ""
    return f"link {status.name} {status.state}{error}"


@dataclass(init=False, slots=True)
class LinkEvents:
    """What changed on the links in one step."""

    cause: str | None = None  # fault now, for this reason
    came_back: bool = False  # a link is connected again: re-synchronise the drives
    rebooted: bool = False  # a drive newly reports a reboot: re-seed the odometry

    def __init__(self, cause: str | None = None, came_back: bool = False, rebooted: bool = False) -> None:
        # Spelt out: mypyc (`make fast`) leaves a dataclass-made __init__ interpreted, at 5-40x.
        self.cause = cause
        self.came_back = came_back
        self.rebooted = rebooted


@dataclass(slots=True)
class _Seen:
    """One link as the previous step saw it."""

    status: LinkStatus
    resync_since_s: float | None = None  # connected again at this time; drives must report after it
    bus_off_times_s: deque[float] = field(default_factory=deque)


class LinkWatch:
    """The links' states, their bus-off history and the re-synchronisation after a return."""

    def __init__(self, bus_off_limit: int = BUS_OFF_LIMIT, bus_off_window_s: float = BUS_OFF_WINDOW_S) -> None:
        if bus_off_limit < 1 or not bus_off_window_s > 0.0:
            raise ValueError("bus_off_limit must be >= 1 and bus_off_window_s > 0")
        self.bus_off_limit = bus_off_limit
        self.bus_off_window_s = bus_off_window_s
        self.latched: str | None = None  # a fault no reset clears
        self.current: tuple[LinkStatus, ...] = ()
        self._seen: list[_Seen] = []
        self._rebooted = ("", "")  # the drives' reboot reports of the last step

    def update(self, links: Sequence[LinkStatus], now_s: float, right: DriveStatus, left: DriveStatus) -> LinkEvents:
        """Take this step's link states and drive statuses; what the machine must do about them."""
        events = self._update_links(links, now_s)
        was_r, was_l = self._rebooted
        now_r, now_l = self._rebooted = (right.rebooted, left.rebooted)
        events.rebooted = bool((now_r and not was_r) or (now_l and not was_l))  # newly reported by either
        self._note_drives(right, left)
        return events

    def _update_links(self, links: Sequence[LinkStatus], now_s: float) -> LinkEvents:
        events = LinkEvents()
        self.current = tuple(links)
        for i, status in enumerate(links):
            if i == len(self._seen):
                self._seen.append(_Seen(status))  # first sight: its past is not news
                if status.state != LINK_CONNECTED:
                    events.cause = events.cause or link_text(status)
                continue
            seen = self._seen[i]
            before = seen.status
            if status is before and status.state == LINK_CONNECTED and not seen.bus_off_times_s:
                continue  # the very status of the last step (ports hand over one object until it changes)
            seen.status = status
            self._count_bus_offs(seen, status, before.bus_offs, now_s)
            if status.state != LINK_CONNECTED:
                seen.resync_since_s = None
                events.cause = events.cause or link_text(status)
                continue
            if before.state != LINK_CONNECTED or status.losses > before.losses:
                seen.resync_since_s = now_s
                events.came_back = True
                if before.state == LINK_CONNECTED:  # lost and back between two steps
                    events.cause = events.cause or f"link {status.name} was lost: {status.error}"
            if status.bus_offs > before.bus_offs:
                events.cause = events.cause or f"link {status.name}: bus-off"
            elif status.restarts > before.restarts:
                events.cause = events.cause or f"link {status.name}: controller restarted after a bus-off"
        return events

    def _count_bus_offs(self, seen: _Seen, status: LinkStatus, before: int, now_s: float) -> None:
        times = seen.bus_off_times_s
        for _ in range(max(0, status.bus_offs - before)):
            times.append(now_s)
        while times and now_s - times[0] > self.bus_off_window_s:
            times.popleft()
        if len(times) >= self.bus_off_limit and self.latched is None:
            self.latched = (f"link {status.name}: {len(times)} bus-offs within {self.bus_off_window_s:.0f} s; "
                            "latched until the daemon is restarted (check wiring, termination, bitrate)")

    def _note_drives(self, right: DriveStatus, left: DriveStatus) -> None:
        """A link's re-synchronisation is done once both drives reported after it came back (a
        rebooted drive need not: it may send nothing until the reset configures it again)."""
        for seen in self._seen:
            since = seen.resync_since_s
            if since is None:
                continue
            if all(st.rebooted or (st.alive_stamp_s is not None and st.alive_stamp_s > since) for st in (right, left)):
                seen.resync_since_s = None

    def reset_blocker(self) -> str | None:
        """Why a reset may not re-arm now (a latched fault, a link down, drives not re-synchronised)."""
        if self.latched is not None:
            return self.latched
        for seen in self._seen:
            status = seen.status
            if status.state != LINK_CONNECTED:
                return link_text(status)
            if seen.resync_since_s is not None:
                return f"link {status.name} is back; waiting for both drives to report after the re-synchronisation"
        return None

    def summary(self) -> str:
        """The worst state over every link: "lost", "reconnecting" or "connected" (none: "connected")."""
        states = {s.state for s in self.current}
        for state in ("lost", "reconnecting"):
            if state in states:
                return state
        return LINK_CONNECTED
