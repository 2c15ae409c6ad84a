"""Waypoint trajectories: a polyline driven straight between corners, turning on the spot at each.

# spec: docs/controllers.md §4 (`waypoints`: heading follows each segment). A polyline's heading
# jumps at a corner, which no finite yaw rate follows while moving, so the reference slows into
# every corner to rest (`MotionLimits.accel_m_s2`), turns on the spot to the next segment's
# heading within `angular_speed_rad_s` / `angular_accel_rad_s2`, and accelerates away again.
# Consecutive collinear segments (same heading within 1e-9 rad) are one straight run: no stop.
The first run starts at the robot's current speed; `restarted(v0)` gives the same path from
another start speed in O(1), so a long polyline can be built off the control thread.
Units: m, rad, s. Pure.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence

from wmr_drive.core.angles import wrap_to_pi
from wmr_drive.core.profile import TrapezoidProfile
from wmr_drive.core.trajectories import MotionLimits, Reference, Trajectory, TrajectoryError

__all__ = ["WaypointTrajectory", "waypoints"]

_COLLINEAR_RAD = 1e-9  # a heading change below this is no corner


class WaypointTrajectory(Trajectory):
    """Phases alternate: run (straight, profile in m) and turn (on the spot, profile in rad).

    Phase k >= 1 starts at first_duration + _t_rel[k]; only phase 0 depends on the start speed.
    """

    __slots__ = ("_headings", "_limits", "_profiles", "_px", "_py", "_t_first", "_t_rel", "_turn", "_ux", "_uy")

    def __init__(self, px: tuple[float, ...], py: tuple[float, ...], ux: tuple[float, ...], uy: tuple[float, ...],
                 headings: tuple[float, ...], turn: tuple[float, ...], profiles: tuple[TrapezoidProfile, ...],
                 limits: MotionLimits, final: tuple[float, float, float]) -> None:
        self._px, self._py, self._ux, self._uy = px, py, ux, uy
        self._headings, self._turn, self._profiles, self._limits = headings, turn, profiles, limits
        t_rel = [0.0]
        for p in profiles[1:]:
            t_rel.append(t_rel[-1] + p.duration_s)
        self._t_rel = tuple(t_rel)  # start of phase k, relative to the end of phase 0 (k >= 1)
        self._t_first = profiles[0].duration_s
        super().__init__("waypoints", self._t_first + t_rel[-1], final)

    def restarted(self, start_speed_m_s: float) -> WaypointTrajectory:
        """The same path with its first run starting at start_speed_m_s [m/s]."""
        first = self._profiles[0]
        profile = TrapezoidProfile(first.length, max(0.0, start_speed_m_s), first.max_speed, first.accel)
        return WaypointTrajectory(self._px, self._py, self._ux, self._uy, self._headings, self._turn,
                          (profile, *self._profiles[1:]), self._limits, self._final)

    def _phase(self, t_s: float) -> tuple[int, float]:
        """(phase index, time since that phase started [s])."""
        if t_s < self._t_first:
            return (0, t_s)
        rel = t_s - self._t_first
        k = min(max(bisect.bisect_right(self._t_rel, rel), 1), len(self._profiles) - 1)
        return (k, rel - self._t_rel[k - 1])

    def _sample_moving(self, t_s: float, ref: Reference) -> None:
        k, tau = self._phase(t_s)
        q, rate, acc = self._profiles[k].sample(tau)
        ref.x_m, ref.y_m = self._px[k] + self._ux[k] * q, self._py[k] + self._uy[k] * q
        turn = self._turn[k]
        ref.theta_rad = self._headings[k] + turn * q
        if turn == 0.0:
            ref.v_m_s, ref.a_m_s2 = rate, acc
            ref.omega_rad_s = ref.alpha_rad_s2 = 0.0
        else:
            ref.v_m_s = ref.a_m_s2 = 0.0
            ref.omega_rad_s, ref.alpha_rad_s2 = turn * rate, turn * acc

    def _stop_state(self, t_s: float) -> tuple[Reference, float]:
        ref = self.sample(t_s)
        if not t_s < self.duration_s:
            return (ref, 0.0)
        k, tau = self._phase(max(0.0, t_s))
        return (ref, self._profiles[k].remaining(tau))


def waypoints(
    points: Sequence[tuple[float, float]],
    speed_m_s: float,
    *,
    theta0_rad: float = 0.0,
    start_speed_m_s: float = 0.0,
    limits: MotionLimits = MotionLimits(),  # noqa: B008 (frozen, immutable default)
) -> Trajectory:
    """Through `points` [m] at up to speed_m_s, stopping and turning on the spot at each corner.

    Each run's heading is on the branch nearest the previous one, the first nearest theta0_rad.
    Raises TrajectoryError for fewer than 2 points or a zero-length segment.
    """
    if len(points) < 2:
        raise TrajectoryError(f"points: expected at least 2 points, got {len(points)}")
    runs: list[tuple[tuple[float, float], tuple[float, float], float]] = []  # (start, end, heading)
    heading = theta0_rad
    for i, ((xa, ya), (xb, yb)) in enumerate(itertools.pairwise(points)):
        if not math.hypot(xb - xa, yb - ya) > 0.0:
            raise TrajectoryError(f"points[{i + 1}]: equals points[{i}] (zero-length segment)")
        new = heading + wrap_to_pi(math.atan2(yb - ya, xb - xa) - heading)
        if runs and abs(new - heading) < _COLLINEAR_RAD:
            runs[-1] = (runs[-1][0], (xb, yb), heading)  # collinear: the run goes on
            continue
        heading = new
        runs.append(((xa, ya), (xb, yb), heading))
    # One row per phase: (x, y, ux, uy, heading at its start, turn sign or 0 for a run, profile).
    phases: list[tuple[float, float, float, float, float, float, TrapezoidProfile]] = []
    for i, ((xa, ya), (xb, yb), h) in enumerate(runs):
        if i > 0:  # turn on the spot at the corner (xa, ya), from the previous run's heading to h
            before = phases[-1][4]
            delta = h - before
            spin = TrapezoidProfile(abs(delta), 0.0, limits.angular_speed_rad_s, limits.angular_accel_rad_s2)
            phases.append((xa, ya, 0.0, 0.0, before, math.copysign(1.0, delta), spin))
        length = math.hypot(xb - xa, yb - ya)
        v0 = max(0.0, start_speed_m_s) if i == 0 else 0.0
        run = TrapezoidProfile(length, v0, speed_m_s, limits.accel_m_s2)
        phases.append((xa, ya, (xb - xa) / length, (yb - ya) / length, h, 0.0, run))
    px, py, ux, uy, headings, turn, profiles = (tuple(col) for col in zip(*phases, strict=True))
    end = runs[-1][1]
    return WaypointTrajectory(px, py, ux, uy, headings, turn, profiles,
                      limits, (end[0], end[1], runs[-1][2]))
