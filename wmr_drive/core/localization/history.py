"""The estimator's memory: one entry per control tick and the fixes applied since. Pure.

# spec: calibration.md §1.7. Each tick keeps its nominal rim travels (the inputs to replay) and
# the state after it, so a fix captured at t_c is applied by going back to the last tick before
# t_c, predicting the fraction of the next tick up to t_c, updating, and re-running the later
# ticks from their stored increments (the exact EKF for a delayed measurement; out-of-order
# fixes need nothing special). The fixes applied since are kept with the decision taken when
# they were first applied, so a replay re-applies them the same way.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from wmr_drive.core.localization.ekf import Matrix
from wmr_drive.core.localization.fix import PoseFix

__all__ = ["Applied", "Decision", "History", "Tick"]


@dataclass(slots=True)
class Tick:
    """A control tick at t_s [s]: nominal rim travels [m], state and covariance after it, distance so far [m]."""

    t_s: float
    u_r_m: float
    u_l_m: float
    x: list[float]
    p: Matrix
    dist_m: float  # cumulative mean wheel travel up to the end of this tick (parked freeze)
    turn_rad: float  # cumulative predicted heading change, by the encoders alone (l_a turn rule)


@dataclass(frozen=True, slots=True)
class Decision:
    """How an accepted fix was applied: which parameters it could move, and whether the pose
    covariance was boosted first (the transient guard)."""

    update_multipliers: bool
    update_track: bool
    boost: bool


@dataclass(frozen=True, slots=True)
class Applied:
    """An accepted fix at (clamped) capture time t_s; seq orders fixes with equal stamps."""

    t_s: float
    seq: int
    fix: PoseFix
    decision: Decision


class History:
    """Ticks (oldest first) covering keep_s seconds, and the fixes applied within them."""

    __slots__ = ("_times", "fixes", "keep_s", "ticks", "trimmed")

    def __init__(self, keep_s: float) -> None:
        self.keep_s = keep_s
        self.ticks: list[Tick] = []
        self._times: list[float] = []
        self.fixes: list[Applied] = []
        self.trimmed = False  # True once the first tick was forgotten: it is no longer the start

    def __len__(self) -> int:
        return len(self.ticks)

    @property
    def newest(self) -> Tick:
        return self.ticks[-1]

    @property
    def oldest_t_s(self) -> float:
        return self._times[0]

    def append(self, tick: Tick) -> None:
        """Add the newest tick; forget ticks and fixes older than keep_s (in chunks: cheap per tick)."""
        self.ticks.append(tick)
        self._times.append(tick.t_s)
        horizon = tick.t_s - self.keep_s
        if len(self._times) > 16 and self._times[16] < horizon:
            cut = bisect.bisect_left(self._times, horizon) - 1
            del self.ticks[:cut]
            del self._times[:cut]
            self.trimmed = self.trimmed or cut > 0
            if self.fixes and self.fixes[0].t_s < self._times[0]:
                self.fixes = [a for a in self.fixes if a.t_s >= self._times[0]]

    def replace_from(self, start: int, ticks: list[Tick]) -> None:
        """Overwrite ticks[start:] with a replay of them (same times)."""
        self.ticks[start:] = ticks

    def before(self, t_s: float) -> int:
        """The index j with ticks[j].t_s < t_s <= ticks[j + 1].t_s, or -1 if t_s is not after the oldest."""
        return bisect.bisect_left(self._times, t_s) - 1

    def replay_instant(self, t_s: float) -> float | None:
        """Where a fix captured at t_s is applied: t_s when a tick before it exists; None when
        none does (too old). Start-up: a capture at or before the first tick (the history's anchor)
        with no wheel travel since is the anchor's pose (in lock-step the capture at t = 0 is the
        anchor's own instant): applied just after the anchor rather than counted as too old."""
        if self.before(t_s) >= 0:
            return t_s
        if len(self.ticks) < 2 or self.ticks[0].dist_m != 0.0:
            return None
        return math.nextafter(self._times[0], math.inf)

    def at_or_before(self, t_s: float) -> Tick | None:
        """The last tick at or before t_s, or None."""
        i = bisect.bisect_right(self._times, t_s) - 1
        return self.ticks[i] if i >= 0 else None

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        """(x, y, theta) interpolated at t_s, which must be after the oldest tick and not after the newest."""
        j = self.before(t_s)
        a, b = self.ticks[j], self.ticks[j + 1]
        f = (t_s - a.t_s) / (b.t_s - a.t_s) if b.t_s > a.t_s else 1.0
        return (a.x[0] + f * (b.x[0] - a.x[0]), a.x[1] + f * (b.x[1] - a.x[1]), a.x[2] + f * (b.x[2] - a.x[2]))

    def fixes_after(self, t_s: float) -> list[Applied]:
        """Applied fixes captured after t_s, in time order (ties: arrival order)."""
        return sorted((a for a in self.fixes if a.t_s > t_s), key=lambda a: (a.t_s, a.seq))

    def add_fix(self, applied: Applied) -> None:
        self.fixes.append(applied)

    def forget_fixes(self) -> None:
        self.fixes.clear()
