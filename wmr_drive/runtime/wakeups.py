"""Wake-ups of the threads that consume the control loop's samples and state, each at its own rate.

A publisher that wants samples at 50 Hz from a 100 Hz loop should wake 50 times a second, not
100 times to skip every other sample: each wake-up costs the machine a context switch and, on a
loaded core, can preempt the control thread. So the control thread decides, with one float
comparison per consumer and cycle, whether this cycle's sample is the one a consumer wants, and
sets that consumer's event only then.

Times are the loop's own (`now_s` of the cycle: monotonic seconds in real time, simulated
seconds in lock-step).
"""

from __future__ import annotations

import threading

__all__ = ["FanOutEvent", "SampleWakeups"]


class _Wakeup:
    __slots__ = ("event", "next_t_s", "period_s")

    def __init__(self, period_s: float) -> None:
        self.event = threading.Event()
        self.period_s = period_s
        self.next_t_s: float | None = None  # the loop time of the next wanted sample [s]


class SampleWakeups:
    """Events set by the control thread, each once per `period_s` of loop time (see the module)."""

    def __init__(self, loop_period_s: float) -> None:
        # A cycle within half a loop period of a wanted instant is the one nearest it: cycles
        # start late by a varying amount (the machine's jitter), never earlier than their deadline.
        self._tolerance_s = 0.5 * loop_period_s
        self._items: tuple[_Wakeup, ...] = ()
        # Deferred: after_cycle only notes the events due and flush() sets them. The real-time
        # runner defers them to after its cycle: a woken thread can take the control thread's
        # CPU (and then the GIL) at once, which must not come before the cycle's writes are done.
        self.deferred = False
        self._due: list[threading.Event] = []

    def add(self, period_s: float) -> threading.Event:
        """A new event, set after the first cycle at or after each multiple of `period_s` [s] of
        loop time, counted from the first cycle after this call (0: after every cycle)."""
        if not period_s >= 0.0:
            raise ValueError(f"period_s must be >= 0, got {period_s}")
        item = _Wakeup(period_s)
        self._items = (*self._items, item)  # replaced, not mutated: the control thread iterates it
        return item.event

    def after_cycle(self, t_s: float) -> None:
        """Called by the control thread once its cycle at `t_s` [s] has handed its sample over."""
        for item in self._items:
            due = item.next_t_s
            if due is not None and t_s < due - self._tolerance_s:
                continue
            if self.deferred:
                self._due.append(item.event)
            else:
                item.event.set()
            if due is None or t_s > due + item.period_s:
                due = t_s  # the first, or after a stall: restart the grid here rather than catch up
            item.next_t_s = due + item.period_s

    def flush(self) -> None:
        """Set the events a deferred after_cycle found due (nothing when not deferred)."""
        if self._due:
            for event in self._due:
                event.set()
            self._due.clear()


class FanOutEvent(threading.Event):
    """A threading.Event whose `set()` also sets every event handed out by `follow()`.

    State changes have several consumers (the status publisher, the main thread's READY and log
    lines), each of which clears its event when it has dealt with it: one shared Event would let
    one consumer's clear() hide a change from the other.
    """

    def __init__(self) -> None:
        super().__init__()
        self._followers: tuple[threading.Event, ...] = ()

    def follow(self, event: threading.Event | None = None) -> threading.Event:
        """`event` (default: a new one), set from now on whenever this one is set; one event may
        follow several (a thread waiting for any of them)."""
        event = event if event is not None else threading.Event()
        self._followers = (*self._followers, event)  # replaced, not mutated: set() iterates it
        return event

    def set(self) -> None:
        super().set()
        for event in self._followers:
            event.set()
