"""Control-loop timing statistics: lateness, compute time, period, overruns.

The control thread records three floats per cycle into preallocated ring buffers (no
allocation on the hot path); readers on other threads compute percentiles from a copy.
A reader may see a buffer mid-update: statistics are approximate by design, never blocking.
"""

from __future__ import annotations

from array import array

import numpy as np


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

    def _recent(self, buf: array[float]) -> np.ndarray:
        n = min(self.cycles, self._window)
        data = np.frombuffer(buf, dtype=np.float64).copy()
        return data[:n] if self.cycles < self._window else data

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
        lat_p50, lat_p99 = np.percentile(lat, [50, 99])
        comp_p50, comp_p99 = np.percentile(comp, [50, 99])
        out["lateness_p50_us"] = float(lat_p50 * 1e6)
        out["lateness_p99_us"] = float(lat_p99 * 1e6)
        out["lateness_max_us"] = float(lat.max() * 1e6)
        out["cycle_p50_us"] = float(comp_p50 * 1e6)
        out["cycle_p99_us"] = float(comp_p99 * 1e6)
        per = per[per > 0.0]
        out["period_p50_ms"] = float(np.median(per) * 1e3) if per.size else 0.0
        return out
