"""Log lines for the localization's trouble, on changes only, written off the control thread.

The control thread publishes one LocalizationStatus per cycle with its sample and never formats
or logs anything about it; the supervising thread (`wmr_drive/cli/supervise.py`, about once a
second) hands the latest one to `LocalizationReporter.report`, which logs:

* every mode change it sees: fused, dead_reckoning, lost (a change and its return within one
  look are not seen as a mode change, but the counters below still show them);
* a counter that increased since its last line (fixes rejected by the gate, too old, out of
  range, parameter clamps, re-acquisitions, numerical failures), at most one line per counter per
  `min_interval_s` (10 s): an increase inside that window is held and reported, summed, at the
  next look after it.

No clock is read here: the caller passes the time.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from wmr_drive.core.localization import LocalizationStatus

__all__ = ["COUNTER_LINES", "LocalizationReporter"]

log = logging.getLogger("wmr_drive")


@dataclass(frozen=True, slots=True)
class _CounterLine:
    level: int
    what: str  # completes "localization: N <what>"


# LocalizationStatus counter -> how its increase is logged. guard_holds is left out: a hold is
# the guard doing its job on every slip, not trouble.
COUNTER_LINES: dict[str, _CounterLine] = {
    "rejected": _CounterLine(logging.INFO, "fix(es) rejected by the chi-square gate (outliers, or the pose is off)"),
    "too_old": _CounterLine(logging.WARNING, "fix(es) too old, dropped: captured more than localization.history_s "
                                             "before the newest control tick (a late source or a clock offset)"),
    "out_of_range": _CounterLine(logging.WARNING, "fix(es) out of range, dropped: non-finite, or stamped ahead of "
                                                  "the loop's clock (the source's clock runs ahead)"),
    "clamped": _CounterLine(logging.WARNING, "parameter clamp(s): an estimate hit localization.multiplier_bounds or "
                                             "track_bounds_fraction (a fault indicator: a wrong config or lever "
                                             "arm, a slipping wheel, a bad fix source)"),
    "reacquired": _CounterLine(logging.INFO, "re-acquisition(s) after lost"),
    "failed": _CounterLine(logging.ERROR, "fix(es) dropped after a numerical error in the filter"),
}


class LocalizationReporter:
    """Remembers what it last logged; `report` logs what changed since (see the module docstring)."""

    def __init__(self, *, min_interval_s: float = 10.0, logger: logging.Logger = log) -> None:
        self._min_interval_s = min_interval_s
        self._log = logger
        self._mode = "dead_reckoning"  # the estimator's mode before its first fix
        self._accepted = 0
        self._reported = dict.fromkeys(COUNTER_LINES, 0)  # counts at their last line (0: since start)
        self._next_s = dict.fromkeys(COUNTER_LINES, -math.inf)

    def report(self, status: LocalizationStatus | None, now_s: float, *, flush: bool = False) -> None:
        """Log the changes of `status` (the latest cycle's) since the last call; now_s: any monotonic
        time [s]. flush: report held counter increases regardless of the rate limit (at the stop)."""
        if status is None:
            return
        if status.mode != self._mode:
            self._mode_line(self._mode, status)
            self._mode = status.mode
        self._accepted = status.accepted
        for name, line in COUNTER_LINES.items():
            count = getattr(status, name)
            delta = count - self._reported[name]
            if delta <= 0 or (now_s < self._next_s[name] and not flush):
                continue
            self._log.log(line.level, "localization: %d %s (%d since start)", delta, line.what, count)
            self._reported[name] = count
            self._next_s[name] = now_s + self._min_interval_s

    def _mode_line(self, before: str, status: LocalizationStatus) -> None:
        new = status.mode
        age = "" if status.last_fix_age_s is None else f"; last accepted fix {status.last_fix_age_s:.1f} s old"
        if new == "lost":
            self._log.warning("localization: lost (%s -> lost): fixes rejected in a row; a tracking robot holds "
                              "until agreeing fixes re-acquire (%d rejected since start%s)",
                              before, status.rejected, age)
        elif before == "lost":
            self._log.info("localization: re-acquired (lost -> %s); the trajectory resumes", new)
            self._reported["reacquired"] = status.reacquired  # this line says it
        elif new == "fused":
            first = self._accepted == 0
            self._log.info("localization: fused (%s -> fused): %s", before,
                           "first pose from agreeing fixes, the controller tracks the fused pose" if first
                           else "fixes accepted again")
        else:
            self._log.warning("localization: %s (%s -> %s): no fix accepted within localization.fused_timeout_s%s; "
                              "the pose drifts with the wheels", new, before, new, age)
