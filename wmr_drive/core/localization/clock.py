"""The offset between a fix source's clock and the control loop's clock, from the fixes alone. Pure.

# spec: calibration.md §1.7 "Clocks", option (b).
For a source whose clock is not synchronised with the robot's (`localization.source_clock:
unsynchronised`), each fix carries its capture stamp on the source's clock and its arrival time
on the loop clock. arrival - capture = offset + transport latency, and the latency is >= its
minimum; so the running minimum of (arrival - capture) over the last `window_s` of arrivals is
offset + the smallest latency seen, and a fix is stamped

    t_capture (loop clock) = capture + min over the window (arrival - capture) - min_latency_s

where min_latency_s is the smallest transport latency expected (measured once; 0 stamps a fix at
the arrival of the quickest one, i.e. every fix min-latency late). Kept per `source` string: two
sources have two clocks. A source whose clock jumps is followed at once when the jump makes the
difference smaller (its clock went forward, or the latency dropped), and after `window_s` when it
makes it larger (the older, smaller minimum must leave the window first). A stamp therefore never
lands after its arrival minus min_latency_s: never in the future of the loop.

The arrival time is the instant the fix reached this host, read on the loop clock by whoever
receives it (the Zenoh ingestion in `run`, the simulated network's arrival instant in lock-step),
not the cycle that dequeues it: that cycle adds 0 to 1 control period of quantisation plus the
control thread's scheduling delay, which is not transport latency (and, for a source whose rate
divides the loop's, the same for every fix, so the minimum would not remove it).
No clock here: every time comes in as an argument (seconds).
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["MAX_SOURCES", "ClockOffset"]

MAX_SOURCES = 8  # distinct `source` strings tracked; the one heard from least recently is forgotten


class _Window:
    """Running minimum of one source's (arrival - capture) over the last window_s of arrivals."""

    __slots__ = ("arrivals", "minima", "newest_s")

    def __init__(self) -> None:
        self.arrivals: deque[float] = deque()  # every arrival in the window (their count is reported)
        self.minima: deque[tuple[float, float]] = deque()  # (arrival, difference), differences increasing
        self.newest_s = -math.inf

    def add(self, arrival_s: float, difference_s: float, window_s: float) -> float:
        arrival_s = max(arrival_s, self.newest_s)  # arrivals come in order; a stray older one counts as now
        self.newest_s = arrival_s
        self.arrivals.append(arrival_s)
        minima = self.minima
        while minima and minima[-1][1] >= difference_s:
            minima.pop()
        minima.append((arrival_s, difference_s))
        oldest_s = arrival_s - window_s
        while self.arrivals[0] < oldest_s:
            self.arrivals.popleft()
        while minima[0][0] < oldest_s:  # the newest entry is never older than the window: this stops
            minima.popleft()
        return minima[0][1]


class ClockOffset:
    """Per source: the loop clock minus the source's clock, plus the smallest latency seen [s]."""

    def __init__(self, window_s: float, min_latency_s: float = 0.0) -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"clock window: expected a finite number of seconds > 0, got {window_s!r}")
        if not (math.isfinite(min_latency_s) and min_latency_s >= 0.0):
            raise ValueError(f"min latency: expected a finite number of seconds >= 0, got {min_latency_s!r}")
        self.window_s = window_s
        self.min_latency_s = min_latency_s
        self._windows: dict[str, _Window] = {}
        self.last_source: str | None = None  # the source of the newest fix stamped

    def stamp(self, source: str, t_capture_source_s: float, t_arrival_s: float) -> float:
        """The capture time on the loop clock [s] of a fix stamped t_capture_source_s on the source's
        clock that arrived at t_arrival_s [s, loop clock]; updates the source's estimate first.
        ValueError for a non-finite time (nothing is recorded)."""
        if not (math.isfinite(t_capture_source_s) and math.isfinite(t_arrival_s)):
            raise ValueError(f"clock offset: non-finite stamp (capture {t_capture_source_s!r}, "
                             f"arrival {t_arrival_s!r})")
        window = self._windows.pop(source, None)  # re-inserted last: the dict is in order of use
        if window is None:
            window = _Window()
            if len(self._windows) >= MAX_SOURCES:
                del self._windows[next(iter(self._windows))]
        self._windows[source] = window
        self.last_source = source
        offset_s = window.add(t_arrival_s, t_arrival_s - t_capture_source_s, self.window_s)
        return t_capture_source_s + offset_s - self.min_latency_s

    def offset_s(self, source: str | None = None) -> float | None:
        """The current estimate for source (default: the newest fix's) [s]; None before its first fix."""
        window = self._windows.get(source if source is not None else self.last_source or "")
        if window is None or not window.minima:
            return None
        return window.minima[0][1] - self.min_latency_s

    def samples(self, source: str | None = None) -> int:
        """How many fixes of source (default: the newest fix's) are in the window the estimate is over."""
        window = self._windows.get(source if source is not None else self.last_source or "")
        return 0 if window is None else len(window.arrivals)
