"""Control-loop timing statistics: lateness, compute time, period, overruns.

The control thread records three floats per cycle into preallocated ring buffers (no
allocation on the hot path); readers on other threads compute percentiles from a copy.
A reader may see a buffer mid-update: statistics are approximate by design, never blocking.
Percentiles are numpy's default (linear interpolation between the closest ranks), computed
here in plain Python: 2048 values twice a second do not need numpy, and not importing it saves
every daemon and simulation start about a tenth of a second.
"""

from __future__ import annotations

import bisect
import math
from array import array
from collections.abc import Sequence


def percentile(sorted_values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100) of ascending `sorted_values`, as numpy.percentile's default."""
    n = len(sorted_values)
    if n == 0:
        raise ValueError("percentile of no values")
    rank = (n - 1) * q / 100.0
    lo = math.floor(rank)
    hi = min(lo + 1, n - 1)
    low = sorted_values[lo]
    return low + (sorted_values[hi] - low) * (rank - lo)


class LoopStats:
    """Ring buffers of the last `window` cycles; times in seconds, summaries in µs."""

    def __init__(self, rate_hz: float, window: int = 2048) -> None:
        self.rate_hz = rate_hz
        self._window = window
        self._lateness_s = array("d", bytes(8 * window))
        self._compute_s = array("d", bytes(8 * window))
        self._period_s = array("d", bytes(8 * window))
        self._index = 0
        self.cycles = 0
        self.overruns = 0
        self.max_lateness_s = 0.0

    def record(self, lateness_s: float, compute_s: float, period_s: float) -> None:
        """One cycle: how late it started, how long it computed, time since the previous start."""
        i = self._index
        self._lateness_s[i] = lateness_s
        self._compute_s[i] = compute_s
        self._period_s[i] = period_s
        self._index = (i + 1) % self._window
        self.cycles += 1
        if lateness_s > self.max_lateness_s:
            self.max_lateness_s = lateness_s

    def count_overrun(self) -> None:
        self.overruns += 1

    def _recent(self, buf: array[float]) -> list[float]:
        """The recorded values of `buf` (all of the window once it is full), ascending."""
        data = buf.tolist()  # a copy first: the control thread keeps writing
        if self.cycles < self._window:
            del data[self.cycles:]
        data.sort()  # in place: the copy is ours (summary runs 2048 values x 3 at the status rate)
        return data

    def summary(self) -> dict[str, float]:
        """Over the last `window` cycles: percentiles and max in µs (period in ms), plus counts."""
        out: dict[str, float] = {
            "rate_hz": self.rate_hz,
            "cycles": float(self.cycles),
            "overruns": float(self.overruns),
            "lateness_max_since_start_us": self.max_lateness_s * 1e6,
        }
        if self.cycles == 0:
            out.update(lateness_p50_us=0.0, lateness_p99_us=0.0, lateness_max_us=0.0, cycle_p50_us=0.0,
                       cycle_p99_us=0.0, period_p50_ms=0.0)
            return out
        lat = self._recent(self._lateness_s)
        comp = self._recent(self._compute_s)
        per = self._recent(self._period_s)
        del per[: bisect.bisect_right(per, 0.0)]  # ascending: the unset (first) period is at the front
        out["lateness_p50_us"] = percentile(lat, 50) * 1e6
        out["lateness_p99_us"] = percentile(lat, 99) * 1e6
        out["lateness_max_us"] = lat[-1] * 1e6
        out["cycle_p50_us"] = percentile(comp, 50) * 1e6
        out["cycle_p99_us"] = percentile(comp, 99) * 1e6
        out["period_p50_ms"] = percentile(per, 50) * 1e3 if per else 0.0
        return out
