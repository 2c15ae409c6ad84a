"""Wake-ups of the threads that consume the control loop's samples and state, each at its own rate.

A publisher that wants samples at 50 Hz from a 100 Hz loop should wake 50 times a second, not
100 times to skip every other sample: each wake-up costs the machine a context switch and, on a
loaded core, can preempt the control thread. So the control thread decides, with one float
comparison per consumer and cycle, whether this cycle's sample is the one a consumer wants, and
sets that consumer's event only then. A consumer that never blocks (the Zenoh telemetry: puts
with congestion control DROP) need not be a thread at all: `add_call` has the control thread
call it itself, after the cycle, at its rate: no wake-up, no context switch, no GIL hand-over.

Times are the loop's own (`now_s` of the cycle: monotonic seconds in real time, simulated
seconds in lock-step).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

__all__ = ["FanOutEvent", "SampleCall", "SampleWakeups"]


class _Wakeup:
    __slots__ = ("fire", "next_t_s", "period_s")

    def __init__(self, period_s: float, fire: Callable[[], None]) -> None:
        self.fire = fire  # an event's set(), or a SampleCall's call
        self.period_s = period_s
        self.next_t_s: float | None = None  # the loop time of the next wanted sample [s]


class SampleCall:
    """A consumer the control thread calls itself at its rate (`SampleWakeups.add_call`)."""

    __slots__ = ("_fn",)

    def __init__(self, fn: Callable[[], None]) -> None:
        self._fn: Callable[[], None] | None = fn

    def __call__(self) -> None:
        fn = self._fn
        if fn is not None:
            fn()

    def cancel(self) -> None:
        """No call from now on (one already running on the control thread finishes)."""
        self._fn = None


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
        self._due: list[Callable[[], None]] = []

    def add(self, period_s: float) -> threading.Event:
        """A new event, set after the first cycle at or after each multiple of `period_s` [s] of
        loop time, counted from the first cycle after this call (0: after every cycle)."""
        event = threading.Event()
        self._add(period_s, event.set)
        return event

    def add_call(self, period_s: float, fn: Callable[[], None]) -> SampleCall:
        """As `add`, but the control thread calls `fn()` itself where it would set the event (after
        the cycle; in real time once the cycle's time is taken: see `flush`). For consumers that
        never block; `fn` must not raise (the caller wraps it: an exception would end the loop).
        `cancel()` on the result stops the calls."""
        call = SampleCall(fn)
        self._add(period_s, call)
        return call

    def remove(self, call: SampleCall) -> None:
        """Stop calling `call` (at once, even if the control thread still holds the old list)."""
        call.cancel()
        self._items = tuple(item for item in self._items if item.fire is not call)

    def _add(self, period_s: float, fire: Callable[[], None]) -> None:
        if not period_s >= 0.0:
            raise ValueError(f"period_s must be >= 0, got {period_s}")
        self._items = (*self._items, _Wakeup(period_s, fire))  # replaced, not mutated: see add

    def after_cycle(self, t_s: float) -> None:
        """Called by the control thread once its cycle at `t_s` [s] has handed its sample over."""
        for item in self._items:
            due = item.next_t_s
            if due is not None and t_s < due - self._tolerance_s:
                continue
            if self.deferred:
                self._due.append(item.fire)
            else:
                item.fire()
            if due is None or t_s > due + item.period_s:
                due = t_s  # the first, or after a stall: restart the grid here rather than catch up
            item.next_t_s = due + item.period_s

    def flush(self) -> None:
        """Set the events (and make the calls) a deferred after_cycle found due (nothing when not
        deferred): events first, so a woken thread never waits for a call's work."""
        due = self._due
        if due:
            try:
                for fire in due:
                    if not isinstance(fire, SampleCall):
                        fire()
                for fire in due:
                    if isinstance(fire, SampleCall):
                        fire()
            finally:
                due.clear()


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
