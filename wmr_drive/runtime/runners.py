"""Runners that call ControlCore.cycle: a real-time thread with absolute deadlines, and lock-step.

Real time: deadlines on the monotonic clock at a fixed grid (no drift). An overrun is counted
and the next deadline skips ahead to the next grid point in the future: never a burst of
catch-up cycles. Lock-step: the caller advances the simulated robot to t, then the core runs
its cycle at t, so the feedback it reads is the one the devices sent for that instant.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from wmr_drive.runtime.control import ControlCore
from wmr_drive.runtime.wakeups import FanOutEvent


class RealtimeRunner:
    """The dedicated control thread."""

    def __init__(
        self,
        core: ControlCore,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        on_start: Callable[[], None] | None = None,
        before_cycle: Callable[[float], None] | None = None,
    ) -> None:
        self.core = core
        self._before_cycle = before_cycle  # e.g. an embedded simulator's step, on this thread
        self._clock = clock
        self._sleep = sleep
        self._on_start = on_start  # runs first on the control thread (e.g. realtime priority)
        self._control_thread = threading.Thread(target=self._run, name="wmr-control", daemon=True)
        self.finished = FanOutEvent()  # set when the control thread ends, however it ends
        self.error: BaseException | None = None
        self.stall_s = 0.0  # test hook: the next cycle blocks this long (proves the watchdog stops)

    def start(self) -> None:
        self._control_thread.start()

    def join(self, timeout_s: float | None = None) -> bool:
        self._control_thread.join(timeout_s)
        return not self._control_thread.is_alive()

    @property
    def cycles(self) -> int:
        return self.core.stats.cycles

    def _run(self) -> None:
        try:
            if self._on_start is not None:
                self._on_start()
            self._loop()
        except BaseException as exc:  # the loop must never die silently
            self.error = exc
            try:
                self.core.emergency_stop_from_other_thread(self._clock())
            finally:
                self.finished.set()
            raise
        self.finished.set()

    def _loop(self) -> None:
        core = self.core
        stats = core.stats
        clock = self._clock
        sleep = self._sleep
        period = core.period_s
        deadline = clock()
        last_start = deadline - period
        core.defer_publisher_wakeups()  # woken below, after the cycle: never in its way
        while True:
            now = clock()
            if deadline > now:
                sleep(deadline - now)
                now = clock()
            if self.stall_s > 0.0:
                stall, self.stall_s = self.stall_s, 0.0
                time.sleep(stall)
            if self._before_cycle is not None:
                self._before_cycle(now)
            core.cycle(now)
            end = clock()
            stats.record(now - deadline, end - now, now - last_start)
            core.wake_publishers()
            last_start = now
            if core.stopped.is_set() or core.startup_failure is not None:
                return
            deadline += period
            if end >= deadline:
                stats.count_overrun()
                deadline += (math.floor((end - deadline) / period) + 1) * period


def run_lockstep(
    core: ControlCore,
    advance_to: Callable[[float], None],
    duration_s: float,
    on_cycle: Callable[[float], None] | None = None,
    *,
    perf_clock: Callable[[], float] = time.perf_counter,
) -> int:
    """Run cycles at t = 0, dt, 2 dt, ... up to duration_s; returns the number of cycles run.

    Stops early when the core fails to arm at start-up (core.startup_failure is set).
    """
    period = core.period_s
    n = math.floor(duration_s / period + 1e-9)
    record, cycle, stopped = core.stats.record, core.cycle, core.stopped.is_set  # looked up once, not per cycle
    for k in range(n + 1):
        t = k * period
        advance_to(t)
        start = perf_clock()
        cycle(t)
        record(0.0, perf_clock() - start, period)
        if on_cycle is not None:
            on_cycle(t)
        if core.startup_failure is not None or stopped():
            return k + 1
    return n + 1
